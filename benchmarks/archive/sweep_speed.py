"""Archived one-off (issue 43): two runs on the local pool in 44.3 s against 90.1 s one after the
other, 0.49x (target <= 0.6x); cited in docs/results.md.

A two-run sweep on the local pool against the same two runs one after the other (issue:
the pool must take at most 0.6x the time). Two seeds of one thesis agent on sequential
rooms, fresh run roots each round, rounds alternating; run it on an idle machine::

    python benchmarks/archive/sweep_speed.py --agent ppo --steps 40000 --rounds 2
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

from explab.experiments.studies.thesis import study_rnd_sequential_rooms
from explab.experiments.sweep import sweep


def one(jobs: int, agent: str, steps: int) -> float:
    root = Path(tempfile.mkdtemp(prefix="sweep_speed_"))
    try:
        t0 = time.perf_counter()
        sweep(study_rnd_sequential_rooms(), steps, seeds=[0, 1], only=[f"seqrooms/{agent}"],
              root=root, jobs=jobs, log=lambda s: None, progress_every=0,
              overrides=["eval.every_steps=0", "eval.episodes=10", "tensorboard=false"])
        return time.perf_counter() - t0
    finally:
        shutil.rmtree(root, ignore_errors=True)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--agent", default="ppo")
    ap.add_argument("--steps", type=int, default=40_000)
    ap.add_argument("--rounds", type=int, default=2)
    args = ap.parse_args()
    serial, pooled = [], []
    for _ in range(args.rounds):
        serial.append(one(1, args.agent, args.steps))
        pooled.append(one(2, args.agent, args.steps))
        print(f"one after the other {serial[-1]:.1f} s, pool of 2 {pooled[-1]:.1f} s, "
              f"ratio {pooled[-1] / serial[-1]:.2f}", flush=True)
    print(f"median ratio {sorted(p / s for p, s in zip(pooled, serial))[len(serial) // 2]:.2f} "
          f"(target <= 0.6)")


if __name__ == "__main__":
    main()
