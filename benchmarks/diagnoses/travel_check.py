"""The travel check's table (explab.experiments.travel): every registered method, trained as
the bonus-health check trains it on very-sparse MyWayHome, scores the scripted spawn-to-goal
route against random walks of its length from the spawn; EC also with an archived run's
frozen R-network:

    python benchmarks/diagnoses/travel_check.py [--envs 16 --steps 1000 --passes 5 --warm 250]
        [--seeds 0] [--ec-checkpoint RUN/checkpoint.pt] [--out FILE.md]

One torch thread, so that it can run beside a training run.
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import torch

from explab.experiments.health import build_method, doom_settings, fit, vizdoom_world
from explab.experiments.travel import (
    ARCHIVED_EC,
    MIN_ACCURACY,
    Travel,
    check_travel,
    doom_course,
    load_weights,
)
from explab.registry import METHODS, load_components


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--envs", type=int, default=16)
    p.add_argument("--steps", type=int, default=1000, help="familiar steps per env")
    p.add_argument("--passes", type=int, default=5)
    p.add_argument("--warm", type=int, default=250, help="warm-up (EC's pre-training) steps per env")
    p.add_argument("--seeds", type=int, nargs="+", default=[0])
    p.add_argument("--methods", nargs="*", default=None)
    p.add_argument("--ec-checkpoint", default=str(ARCHIVED_EC), help="'' for none")
    p.add_argument("--out", type=Path, default=None)
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    load_components()
    t0 = time.perf_counter()
    course = doom_course()
    print(f"course: route {course.steps} steps, {course.walks.obs.shape[1]} walks "
          f"({time.perf_counter() - t0:.0f} s)", flush=True)
    rows: list[tuple[int, Travel, float]] = []
    for seed in args.seeds:
        world = vizdoom_world(num_envs=args.envs, steps=args.steps, passes=args.passes, warm=args.warm,
                              seed=seed, settings=doom_settings())
        for name in sorted(METHODS):
            if args.methods and name not in args.methods:
                continue
            t = time.perf_counter()
            method = build_method(world, name, seed=seed)
            fit(method, world)
            rows.append((seed, check_travel(method, course, name), time.perf_counter() - t))
            print(_line(*rows[-1]), flush=True)
        if args.ec_checkpoint and (not args.methods or "ec" in args.methods):
            t = time.perf_counter()
            method = build_method(world, "ec", seed=seed)
            load_weights(method, args.ec_checkpoint)
            rows.append((seed, check_travel(method, course, "ec, archived 10M run's R-network"),
                         time.perf_counter() - t))
            print(_line(*rows[-1]), flush=True)
    text = _table(args, course.steps, rows)
    print(text)
    if args.out is not None:
        args.out.write_text(text)


def _line(seed: int, tr: Travel, secs: float) -> str:
    return (f"seed {seed} {tr.method}: route {tr.route:.4g}, walks median {tr.walk_median:.4g} "
            f"best {tr.walk_best:.4g}, accuracy {tr.accuracy:.3f}: "
            f"{'passed' if tr.passed else 'FAILED: ' + '; '.join(tr.problems)} ({secs:.0f} s)")


def _fmt(x: float) -> str:
    return f"{x:.3g}" if math.isfinite(x) else "–"


def _table(args: argparse.Namespace, steps: int, rows: list[tuple[int, Travel, float]]) -> str:
    lines = [(f"World: {args.envs} envs x {args.steps} familiar steps, {args.passes} passes, warm-up "
              f"{args.warm} steps per env; route {steps} steps; held-out accuracy >= {MIN_ACCURACY}."), "",
             "| seed | method | route | walks: median | best | held-out pair accuracy | verdict | s |",
             "|---:|---|---:|---:|---:|---:|---|---:|"]
    for seed, tr, secs in rows:
        verdict = "pass" if tr.passed else "**fail**: " + "; ".join(tr.problems)
        lines.append(f"| {seed} | {tr.method} | {_fmt(tr.route)} | {_fmt(tr.walk_median)} | "
                     f"{_fmt(tr.walk_best)} | {_fmt(tr.accuracy)} | {verdict} | {secs:.0f} |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
