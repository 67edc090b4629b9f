"""Where one update's time goes for a ViZDoom preset, and what ``overlap`` buys, measured on
training runs of the presets as they are:

    python benchmarks/speed/doom_update.py [--presets vizdoom-a2c vizdoom-sgem] [--updates 30]
    python benchmarks/speed/doom_update.py --ab [--steps 40000] [--rounds 1]
    python benchmarks/speed/doom_update.py --lever intrinsic.sgem.embed=policy --presets vizdoom-sgem
    python benchmarks/speed/doom_update.py --lever precision=bf16 --parts --rounds 2

``--set KEY=VALUE ...`` adds overrides to every run of either form.

The first form times the parts of taking turns (overlap off, split envs): the policy's acting,
the envs' steps, the bonus (``score``) and the learner's update, per update of 320 steps.
``--ab`` trains each preset with ``overlap=true env.vectorization=worker`` and with the
taking-turns setting, alternating, for ``--steps`` each, and reports the median
``train/steps_per_s`` of each run's metrics rows after its first three. ``--lever`` trains
each preset overlapped as it is and with the lever's overrides, alternating, the same way;
with ``--parts`` it times the parts of each instead (the first form, alternating).
"""

from __future__ import annotations

import argparse
import collections
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ENV = "env.id=vizdoom:MyWayHome-VerySparse"
TURNS = ["overlap=false", "env.vectorization=split"]
OVERLAP = ["overlap=true", "env.vectorization=worker"]


def profile(preset: str, updates: int, extra: list[str]) -> dict[str, float]:
    from explab.config import build_config
    from explab.experiments.presets import get_preset
    from explab.training.trainer import Trainer

    times: dict[str, float] = collections.defaultdict(float)

    def timed(obj: Any, name: str, key: str) -> None:
        fn = getattr(obj, name)

        def wrapper(*a: Any, **k: Any) -> Any:
            t = time.perf_counter()
            out = fn(*a, **k)
            times[key] += time.perf_counter() - t
            return out

        setattr(obj, name, wrapper)

    cfg = build_config(get_preset(preset), None, [ENV, *TURNS, "progress=false", "tensorboard=false", *extra])
    tr = Trainer(cfg, run_dir=Path(tempfile.mkdtemp()) / "run")
    try:
        if tr.intrinsic is not None and tr.intrinsic.needs_warmup:
            tr.warmup()
        timed(tr.learner, "act", "act")
        timed(tr.envs, "step", "env")
        if tr.intrinsic is not None:
            timed(tr.intrinsic, "score", "bonus")
        timed(tr.learner, "learn", "update")
        for i in range(5 + updates):
            if i == 5:
                times.clear()
                t0, s0 = time.perf_counter(), tr.global_step
            tr.learn(None, tr._collect_rollout(tr.buffer))
        sps = (tr.global_step - s0) / (time.perf_counter() - t0)
    finally:
        tr.close()
    return {"steps/s": sps, **{k: 1000 * v / updates for k, v in times.items()}}


def train_speed(preset: str, steps: int, extra: list[str]) -> float:
    root = tempfile.mkdtemp()
    cmd = [sys.executable, "-m", "explab.cli", "train", preset, ENV, f"total_steps={steps}",
           "eval.every_steps=0", "progress=false", "tensorboard=false", f"run_root={root}", "name=ab", *extra]
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    from explab.training.metrics import read_csv

    rows = read_csv(Path(root) / "ab" / "seed_0" / "metrics.csv")
    return statistics.median(r["train/steps_per_s"] for r in rows[3:])


def compare(args: argparse.Namespace, header: str, a: list[str], b: list[str]) -> None:
    """Each preset trained with overrides ``a`` then ``b``, ``--rounds`` times, alternating:
    the median steps/s of each and their ratio, a row per preset."""
    print(f"| preset | {header} | ratio |\n|---|---:|---:|---:|")
    for preset in args.presets:
        runs: tuple[list[float], list[float]] = ([], [])
        for _ in range(args.rounds):
            runs[0].append(train_speed(preset, args.steps, a))
            runs[1].append(train_speed(preset, args.steps, b))
        x, y = statistics.median(runs[0]), statistics.median(runs[1])
        print(f"| {preset} | {x:,.0f} | {y:,.0f} | {y / x:.2f} |", flush=True)


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--presets", nargs="+", default=["vizdoom-a2c", "vizdoom-rnd", "vizdoom-sgem"])
    p.add_argument("--updates", type=int, default=30)
    p.add_argument("--ab", action="store_true")
    p.add_argument("--steps", type=int, default=40_000)
    p.add_argument("--rounds", type=int, default=1)
    p.add_argument("--set", nargs="+", default=[], metavar="KEY=VALUE", help="overrides for every run")
    p.add_argument("--lever", nargs="+", metavar="KEY=VALUE",
                   help="overlapped runs as they are against with these overrides")
    p.add_argument("--parts", action="store_true",
                   help="with --lever: time the parts (the first form) as it is and with the lever, "
                        "alternating --rounds times, the median of each part")
    args = p.parse_args(argv)
    if args.lever and args.parts:
        print("| preset | setting | agent steps/s | act ms | env ms | bonus ms | update ms |\n"
              "|---|---|---:|---:|---:|---:|---:|")
        for preset in args.presets:
            runs: tuple[list[dict[str, float]], list[dict[str, float]]] = ([], [])
            for _ in range(args.rounds):
                runs[0].append(profile(preset, args.updates, args.set))
                runs[1].append(profile(preset, args.updates, [*args.set, *args.lever]))
            for label, rs in (("as it is", runs[0]), (" ".join(args.lever), runs[1])):
                med = {k: statistics.median(r.get(k, 0.0) for r in rs) for k in ("steps/s", "act", "env", "bonus", "update")}
                print(f"| {preset} | {label} | {med['steps/s']:,.0f} | {med['act']:.0f} | {med['env']:.0f} | "
                      f"{med['bonus']:.0f} | {med['update']:.0f} |", flush=True)
        return
    if args.lever:
        compare(args, f"as it is, steps/s | {' '.join(args.lever)}, steps/s",
                [*OVERLAP, *args.set], [*OVERLAP, *args.set, *args.lever])
        return
    if not args.ab:
        print("| preset | agent steps/s | act ms | env ms | bonus ms | update ms |\n|---|---:|---:|---:|---:|---:|")
        for preset in args.presets:
            r = profile(preset, args.updates, args.set)
            print(f"| {preset} | {r['steps/s']:,.0f} | {r['act']:.0f} | {r['env']:.0f} | "
                  f"{r.get('bonus', 0):.0f} | {r['update']:.0f} |")
        return
    compare(args, "taking turns steps/s | overlap steps/s", [*TURNS, *args.set], [*OVERLAP, *args.set])


if __name__ == "__main__":
    main()
