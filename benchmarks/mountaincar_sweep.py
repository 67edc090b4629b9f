"""MountainCarContinuous: plain Gaussian PPO against PPO + ICM over seeds 0-3, same budget.

    python benchmarks/mountaincar_sweep.py --out /tmp/mountaincar [--run-root DIR] [--seeds 0 1 2 3]

Trains the ``mountaincar-ppo`` and ``mountaincar-icm`` presets one run at a time (one torch
thread each) into ``<run-root>/<preset>/seed_<k>`` (``--run-root`` defaults to ``<out>/runs``)
and writes to ``--out``:

- ``results.md``: per preset and seed, the first evaluation step whose (deterministic, 10
  episode) eval return reached the flag threshold (``--threshold``, 90), the final eval return
  and success rate, and the run's wall time; with how many seeds reached the threshold;
- ``results.json``: the same numbers;
- ``mountaincar_eval_return.png`` and ``mountaincar_eval_success.png``: learning curves, the
  mean over seeds with a +/- 1 std band per preset (:func:`explab.analysis.plot_curves`);
- ``<preset>_seed<k>_first_visits.png``: the training step at which each position x velocity
  bin was first visited (:func:`explab.analysis.plot_heatmap`).

It is resumable: a finished run is skipped, an interrupted one is resumed from its checkpoint,
so running it again after a stop (or to redraw the figures) costs nothing but what is left. A
run directory whose saved config differs from what the sweep would train is refused rather
than mixed in. ``--set key=value`` applies to every run (e.g. ``--set total_steps=20000``
for a quick look), so the comparison stays fair.
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
import sys
import time
from pathlib import Path
from typing import Any

from explab.analysis import plot_curves, plot_heatmap
from explab.config import Config, build_config, load_yaml
from explab.errors import ExplabError
from explab.experiments.presets import get_preset
from explab.training import Trainer
from explab.training.metrics import read_csv
from explab.training.trainer import CHECKPOINT, resume_config

PRESETS = ("mountaincar-ppo", "mountaincar-icm")
TIMES = "sweep_time.json"  # per run directory: wall seconds this sweep spent training it
# Keys that do not change what a run computes (where it is written, how it reports).
_IGNORED = ("run_root", "progress", "tensorboard")


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", required=True, type=Path, help="folder for the table and figures")
    p.add_argument("--run-root", type=Path, default=None,
                   help="where the runs go (default <out>/runs)")
    p.add_argument("--presets", nargs="+", default=list(PRESETS), choices=PRESETS)
    p.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2, 3])
    p.add_argument("--threshold", type=float, default=90.0,
                   help="eval return that counts as solved")
    p.add_argument("--set", dest="overrides", nargs="*", default=[], metavar="KEY=VALUE",
                   help="config overrides for every run")
    return p.parse_args(argv)


def _comparable(cfg: Config) -> dict[str, Any]:
    data = cfg.to_dict()
    for key in _IGNORED:
        data.pop(key, None)
    return data


def _finished(run_dir: Path) -> bool:
    """Whether the run in ``run_dir`` has done all its updates (its checkpoint says so)."""
    trainer = Trainer(resume_config(run_dir), run_dir=run_dir, resume=True)
    try:
        return trainer.update_idx >= trainer.num_updates
    finally:
        trainer.close()


def train_one(cfg: Config, run_dir: Path) -> tuple[str, float]:
    """Train, resume or skip the run; returns what was done and its wall seconds in all."""
    times_path = run_dir / TIMES
    spent = json.loads(times_path.read_text())["wall_s"] if times_path.is_file() else 0.0
    resume = (run_dir / CHECKPOINT).is_file()
    if resume:
        saved = Config.from_dict(load_yaml(run_dir / "config.yaml"))
        if _comparable(saved) != _comparable(cfg):
            raise ExplabError(
                f"'{run_dir}' holds a run with other settings than this sweep's (a changed preset "
                f"or --set); delete it or pass another --run-root")
        if _finished(run_dir):
            return "done earlier", spent
    elif run_dir.exists():
        # Started but never checkpointed (stopped in its first 50k steps): nothing to resume.
        print(f"  '{run_dir}' has no checkpoint; starting it again", flush=True)
        shutil.rmtree(run_dir)
    t0 = time.perf_counter()
    trainer = (Trainer(resume_config(run_dir), run_dir=run_dir, resume=True) if resume
               else Trainer(cfg, run_dir=run_dir))
    try:
        trainer.train()
    finally:
        trainer.close()
        spent += time.perf_counter() - t0
        times_path.write_text(json.dumps({"wall_s": spent}))
    return "resumed" if resume else "trained", spent


def summarize(run_dir: Path, threshold: float) -> dict[str, Any]:
    rows = read_csv(run_dir / "eval.csv")
    if not rows:
        raise ExplabError(f"'{run_dir}' has no evaluations in eval.csv")
    first = next((int(r["step"]) for r in rows if r["eval/return"] >= threshold), None)
    last = rows[-1]
    times_path = run_dir / TIMES
    return {
        "first_step_at_threshold": first,
        "final_step": int(last["step"]),
        "final_return": last["eval/return"],
        "final_success": last.get("eval/success", math.nan),
        "best_return": max(r["eval/return"] for r in rows),
        "wall_s": json.loads(times_path.read_text())["wall_s"] if times_path.is_file() else None,
    }


def curve_dirs(run_root: Path, presets: list[str], seeds: list[int]) -> list[Path]:
    """What to hand ``plot_curves``: a preset's run folder (its seeds averaged into one curve)
    where it holds exactly this sweep's seeds, else the seed directories one by one (a curve
    each), so a curve never averages in seeds the table leaves out."""
    dirs: list[Path] = []
    for preset in presets:
        folder = run_root / preset
        present = {p.name for p in folder.glob("seed_*") if p.is_dir()}
        if present == {f"seed_{s}" for s in seeds}:
            dirs.append(folder)
        else:
            dirs += [folder / f"seed_{s}" for s in seeds]
    return dirs


def table(results: dict[str, dict[int, dict[str, Any]]], threshold: float, cfg: Config) -> str:
    lines = [
        f"# {cfg.env.id}: Gaussian PPO with and without ICM",
        "",
        (f"{cfg.total_steps:,} steps per run; evaluation every {cfg.eval.every_steps:,} steps "
         f"over {cfg.eval.episodes} {'deterministic ' if cfg.eval.deterministic else ''}episodes. "
         f"\"First step >= {threshold:g}\" is the first evaluation whose mean return reached "
         f"it (so it is known to the nearest evaluation); \"-\": never."),
        "",
        (f"| preset | seed | first step >= {threshold:g} | final return | final success "
         "| best return | wall time |"),
        "|---|---|---|---|---|---|---|",
    ]
    for preset, seeds in results.items():
        for seed, r in seeds.items():
            step = r["first_step_at_threshold"]
            first = f"{step:,}" if step is not None else "-"
            wall = f"{r['wall_s'] / 60:.1f} min" if r["wall_s"] is not None else "?"
            lines.append(f"| {preset} | {seed} | {first} | {r['final_return']:.1f} | "
                         f"{r['final_success']:.2f} | {r['best_return']:.1f} | {wall} |")
    lines.append("")
    for preset, seeds in results.items():
        solved = sum(r["first_step_at_threshold"] is not None for r in seeds.values())
        finals = [r["final_return"] for r in seeds.values()]
        lines.append(f"- {preset}: {solved} of {len(seeds)} seeds reached {threshold:g}; final "
                     f"return {sum(finals) / len(finals):.1f} on average (min {min(finals):.1f}, "
                     f"max {max(finals):.1f})")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    out: Path = args.out
    run_root: Path = args.run_root if args.run_root is not None else out / "runs"
    overrides = [*args.overrides, f"run_root={run_root}", "progress=false", "tensorboard=false"]
    cfgs = {(p, s): build_config(get_preset(p), overrides=[*overrides, f"seed={s}"])
            for p in args.presets for s in args.seeds}
    results: dict[str, dict[int, dict[str, Any]]] = {p: {} for p in args.presets}
    for (preset, seed), cfg in cfgs.items():
        run_dir = run_root / cfg.name / f"seed_{seed}"
        print(f"{preset} seed {seed}: {run_dir}", flush=True)
        what, wall = train_one(cfg, run_dir)
        results[preset][seed] = summarize(run_dir, args.threshold)
        r = results[preset][seed]
        print(f"  {what} ({wall / 60:.1f} min): final return {r['final_return']:.1f}, first step "
              f">= {args.threshold:g}: {r['first_step_at_threshold']}", flush=True)

    out.mkdir(parents=True, exist_ok=True)
    cfg = next(iter(cfgs.values()))
    (out / "results.md").write_text(table(results, args.threshold, cfg))
    (out / "results.json").write_text(json.dumps(
        {"threshold": args.threshold, "total_steps": cfg.total_steps, "runs": results}, indent=2))
    where = cfg.env.id.split(":", 1)[1]
    curves = curve_dirs(run_root, args.presets, args.seeds)
    figures = [
        plot_curves(curves, out / "mountaincar_eval_return.png", metric="eval/return",
                    title=f"{where}: eval return ({cfg.eval.episodes} episodes)"),
        plot_curves(curves, out / "mountaincar_eval_success.png", metric="eval/success",
                    title=f"{where}: eval success rate"),
    ]
    for preset in args.presets:
        for seed in args.seeds:
            figures.append(plot_heatmap(run_root / preset / f"seed_{seed}",
                                        out / f"{preset}_seed{seed}_first_visits.png",
                                        title=f"{preset}, seed {seed}: first visits"))
    print((out / "results.md").read_text())
    print("figures:\n" + "\n".join(f"  {f}" for f in figures))
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except ExplabError as err:
        print(f"error: {err}", file=sys.stderr)
        sys.exit(2)
