"""How much of the learning rate each of a run's coordinates gets, read from its optimiser.

RMSprop and Adam divide each coordinate's step by ``sqrt(v) + eps``, ``v`` the running mean
of its squared gradient. Where ``sqrt(v)`` is far below ``eps`` the step is about
``lr * g / eps``: ``eps``, not the learning rate, sets the speed. On a rare reward an LSTM's
gradients are tiny (issue 47: the dense LSTM-A2C run's median gradient norm 0.001-0.004), so
this prints, per parameter tensor and over all, the share of coordinates under ``eps`` and the
factor ``sqrt(v) / (sqrt(v) + eps)`` by which their steps shrink, from a run's checkpoint.

    python benchmarks/diagnoses/optimizer_eps.py RUN_DIR_OR_ARCHIVE_OR_CHECKPOINT [...] [--eps 1e-5 1e-8]
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from explab.training.checkpoint import load_checkpoint
from explab.training.run_dir import CHECKPOINT


def second_moments(optimizer_state: dict[str, Any]) -> list[np.ndarray]:
    """Each parameter tensor's ``sqrt(v)``: RMSprop's ``square_avg``, Adam's ``exp_avg_sq``."""
    out = []
    for state in optimizer_state["state"].values():
        v = state.get("square_avg", state.get("exp_avg_sq"))
        if v is not None:
            out.append(np.sqrt(np.asarray(v, dtype=np.float64)))
    return out


def step_factors(rms: np.ndarray, eps: float) -> np.ndarray:
    """By how much ``eps`` shrinks each coordinate's step against ``eps = 0``."""
    return rms / (rms + eps)


def checkpoint_of(path: Path) -> Path:
    """A checkpoint file as given, an archived run's ``checkpoint.pt``, or a run's latest."""
    if path.is_file():
        return path
    return path / "checkpoint.pt" if (path / "checkpoint.pt").is_file() else path / CHECKPOINT


def report(run_dir: Path, eps_values: list[float]) -> list[str]:
    ckpt = load_checkpoint(checkpoint_of(run_dir))
    opt = ckpt["learner"]["optimizer"]
    group = opt["param_groups"][0]
    tensors = second_moments(opt)
    every = np.concatenate([t.ravel() for t in tensors])
    lines = [f"{run_dir} at step {ckpt.get('global_step', '?')}: lr {group['lr']}, the run's eps "
             f"{group.get('eps')}, {every.size:,} coordinates; sqrt(v) percentiles 10/50/90: "
             + " / ".join(f"{x:.2e}" for x in np.percentile(every, [10, 50, 90]))]
    for eps in eps_values:
        f = step_factors(every, eps)
        lines.append(f"eps {eps:g}: {np.mean(every < eps):.0%} of the coordinates under it; step factor "
                     f"median {np.median(f):.3f}, mean {np.mean(f):.3f}")
    lines.append("| tensor | shape | coordinates | median sqrt(v) | " + " | ".join(
        f"median factor, eps {e:g}" for e in eps_values) + " |")
    lines.append("|---|---|---:|---:|" + "---:|" * len(eps_values))
    for k, t in enumerate(tensors):
        lines.append(f"| {k} | {tuple(t.shape)} | {t.size:,} | {np.median(t):.2e} | " + " | ".join(
            f"{np.median(step_factors(t, e)):.3f}" for e in eps_values) + " |")
    return lines


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("run_dirs", nargs="+", type=Path)
    p.add_argument("--eps", nargs="+", type=float, default=[1e-5, 1e-8])
    args = p.parse_args(argv)
    for run_dir in args.run_dirs:
        print("\n".join(report(run_dir, args.eps)), flush=True)


if __name__ == "__main__":
    main()
