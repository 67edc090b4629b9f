"""Archived one-off (issue 43): sequential rooms on one core, Random 4,514, DQN 456, PPO 485, PPO +
RND 325 and rnd-spine 2,873 steps/s (2026-12-18); cited in docs/results.md.

Training speed of the RND thesis's agents (the ``thesis-*`` presets) on one core, and what
it makes of each seed-001 experiment's wall-clock time on this 2-core machine (a pool of two
runs, full and quick). Run it on an idle machine::

    python benchmarks/archive/thesis_speed.py --steps 24000

Each agent trains ``--steps`` steps (after its warm-up) on sequential rooms with one torch
thread; the speed is the steps over the time ``metrics.csv`` logs for them.
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
from pathlib import Path

from explab.experiments.sweep import sweep
from explab.study.archive import training_time
from explab.study.model import studies


def agent_speed(agent: str, steps: int) -> float:
    from explab.experiments.studies.thesis import study_rnd_sequential_rooms

    root = Path(tempfile.mkdtemp(prefix="thesis_speed_"))
    try:
        study = study_rnd_sequential_rooms()
        sweep(study, steps, seeds=[0], only=[f"seqrooms/{agent}"], root=root, jobs=2,
              log=lambda s: None, progress_every=0,
              overrides=["eval.every_steps=0", "eval.episodes=10", "tensorboard=false"])
        run = study.run_dir(study.cells(seeds=[0], only=[f"seqrooms/{agent}"])[0], root)
        return steps / training_time(run)
    finally:
        shutil.rmtree(root, ignore_errors=True)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=24_000)
    args = ap.parse_args()
    agents = ("random", "dqn", "ppo", "rnd", "rnd-tuned")
    speed = {a: agent_speed(a, args.steps) for a in agents}
    for a, v in speed.items():
        print(f"{a:10s} {v:8,.0f} steps/s on one core")
    print("\nexperiment wall-clock on 2 cores (two runs at a time), from these speeds:")
    for name, make in studies().items():
        if not name.startswith("rnd-"):
            continue
        study = make()
        for label, seeds, scale in (("full", None, 1.0), ("quick", 2, 0.25)):
            core_s = sum(study.budget("reduced", c.group, scale)
                         / speed.get(c.method.key, speed["rnd"])
                         for c in study.cells(study.seed_list(seeds)))
            print(f"  {name:26s} {label:5s} {core_s / 2 / 3600:6.1f} h")


if __name__ == "__main__":
    main()
