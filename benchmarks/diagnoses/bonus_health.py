"""The bonus-health check's table: every registered method (and SGEM's variants) trained on a
familiar stream and scored on familiar and novel continuations (explab.experiments.health):

    python benchmarks/diagnoses/bonus_health.py [--world vizdoom|minigrid] [--seeds 0] [--out FILE.md]

ViZDoom (the default): very sparse MyWayHome, familiar the start rooms (MapSpots 15, 14),
novel the rooms beside the armour (25, 26); 16 envs x 1,000 random steps, 5 passes, each
method with the ViZDoom study's settings (``DOOM_METHODS``). MiniGrid: the fast world the
tests use. Writes a markdown table (and prints it); one torch thread, so that it can run
beside a training run.
"""

from __future__ import annotations

import argparse
import math
import shlex
import subprocess
import time
from pathlib import Path

import torch

from explab.experiments.health import (
    Health,
    build_method,
    check_health,
    doom_settings,
    minigrid_world,
    vizdoom_world,
)
from explab.intrinsic.sgem import LEGACY
from explab.registry import METHODS, load_components

#: SGEM's variants beside the registered methods: the first version, and each fix alone
SGEM_VARIANTS: dict[str, dict] = {
    "sgem-v1 (first version)": LEGACY,
    "sgem, beta 0.1": {"beta": 0.1},
    "sgem, bonus at the mean": {"bonus": "mean"},
    "sgem, raw target": {"target_input": "raw"},
    # the paper's shared embedding: LSTM_o reads the policy's encoder (here at its initial
    # weights: the check trains no policy), gradient stopped
    "sgem, policy encoder": {"embed": "policy"},
}


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--world", choices=("vizdoom", "minigrid"), default="vizdoom")
    p.add_argument("--seeds", type=int, nargs="+", default=[0])
    p.add_argument("--methods", nargs="*", default=None, help="labels to run (default: all)")
    p.add_argument("--out", type=Path, default=None)
    p.add_argument("--precision", choices=("fp32", "bf16"), default="fp32",
                   help="the methods' passes, as a run's precision= (the table under bf16)")
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    load_components()
    rows: list[tuple[int, Health, float]] = []
    for seed in args.seeds:
        t0 = time.perf_counter()
        if args.world == "vizdoom":
            settings = doom_settings()
            world = vizdoom_world(seed=seed, settings=settings)
        else:
            world = minigrid_world(seed=seed)
        print(f"world {world.name} seed {seed}: {world.train.steps} x {world.num_envs} steps, "
              f"{time.perf_counter() - t0:.0f} s", flush=True)
        labels = {name: (name, None) for name in sorted(METHODS)}
        labels.update({k: ("sgem", {"sgem": v}) for k, v in SGEM_VARIANTS.items()})
        for label, (method, extra) in labels.items():
            if args.methods and label not in args.methods:
                continue
            t = time.perf_counter()
            health = check_health(build_method(world, method, extra, seed, args.precision), world, label)
            rows.append((seed, health, time.perf_counter() - t))
            print(_line(seed, health, rows[-1][2]), flush=True)
    text = _table(world, args, rows)
    print(text)
    if args.out is not None:
        args.out.write_text(text)


def _line(seed: int, h: Health, secs: float) -> str:
    return (f"seed {seed} {h.method}: familiar {h.familiar_before:.4g} -> {h.familiar_after:.4g} "
            f"({h.drop:.0%} off), novel/familiar {h.ratio_before:.3g} -> {h.ratio_after:.3g}, "
            f"{'passed' if h.passed else 'FAILED: ' + '; '.join(h.problems)} ({secs:.0f} s)")


def _fmt(x: float, pct: bool = False) -> str:
    if not math.isfinite(x):
        return "–"
    return f"{100 * x:.0f} %" if pct else f"{x:.3g}"


def _table(world, args, rows) -> str:
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], check=False, capture_output=True,
                            text=True).stdout.strip()
    cmd = "python benchmarks/diagnoses/bonus_health.py " + f"--world {args.world} --seeds {' '.join(map(str, args.seeds))}"
    if args.methods:
        cmd += " --methods " + shlex.join(args.methods)
    if args.precision != "fp32":
        cmd += f" --precision {args.precision}"
    lines = [(f"`{cmd}` at commit {commit or 'unknown'}, {time.strftime('%Y-%m-%d')}; world "
             f"`{world.name}`: {world.num_envs} envs x {world.train.steps} familiar steps, "
             f"{world.passes} passes in rollouts of {world.num_steps}; passes at a drop of "
             f"{world.min_drop:.0%}, novel/familiar >= {world.min_ratio} and risen, and each "
             "method's floors."), "",
             "| seed | method | familiar before | familiar after | drop | novel/familiar before | after | KL (SGEM) | verdict | s |",
             "|---:|---|---:|---:|---:|---:|---:|---:|---|---:|"]
    for seed, h, secs in rows:
        verdict = "pass" if h.passed else "**fail**: " + "; ".join(h.problems)
        lines.append(f"| {seed} | {h.method} | {_fmt(h.familiar_before)} | {_fmt(h.familiar_after)} | "
                     f"{_fmt(h.drop, True)} | {_fmt(h.ratio_before)} | {_fmt(h.ratio_after)} | "
                     f"{_fmt(h.metrics.get('sgem/kl', math.nan))} | {verdict} | {secs:.0f} |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
