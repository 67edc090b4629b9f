"""Issue 45, item 1: candidate R-networks for EC, each pre-trained the same way on very-sparse
MyWayHome's random steps (the bonus-health world's warm stream), then measured for

* held-out accuracy: balanced, on the pre-training's own held-out stretches and on pairs of
  the travel check's random walks from the spawn;
* the travel check (explab.experiments.travel): the route's bonus against the best walk's;
* cost: CPU milliseconds per gradient step of pre-training (a batch of 64 pairs) and per
  agent step of the bonus (a 20-step rollout of 16 envs, memories filling), one thread:

    python benchmarks/diagnoses/r_network_candidates.py [--warm 250] [--epochs 10]
        [--candidates NAME ...] [--out FILE.md]
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path
from typing import Any

import torch

from explab.experiments.health import build_method, fit, vizdoom_world
from explab.experiments.travel import Travel, check_travel, doom_course

#: label -> ``intrinsic.ec.`` settings over the world's pre-training ones
CANDIDATES: dict[str, dict[str, Any]] = {
    "today's: 4 convs, 64-d; comparator [128, 128]": {},
    "batch-norm comparator, 4 x 512": {"comparator_norm": True, "comparator_hidden": [512] * 4},
    "residual embedding, 512-d": {"embedding": "residual", "embed_dim": 512},
    "residual 512-d + batch-norm comparator": {"embedding": "residual", "embed_dim": 512,
                                               "comparator_norm": True, "comparator_hidden": [512] * 4},
}


def bonus_cost(method: Any, stream: Any, rollouts: int = 3) -> float:
    """CPU ms per agent step of ``compute`` on the stream's first rollouts of 20 steps."""
    batches = stream.batches(20)[:rollouts]
    t = time.process_time()
    for batch in batches:
        method.compute(batch)
    return 1000 * (time.process_time() - t) / sum(b.num_steps * b.num_envs for b in batches)


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--warm", type=int, default=250, help="pre-training steps per env (16 envs)")
    p.add_argument("--epochs", type=float, default=10.0, help="passes over each pair")
    p.add_argument("--candidates", nargs="*", default=None)
    p.add_argument("--out", type=Path, default=None)
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    course = doom_course()
    pre = {"pretrain_steps": args.warm * 16, "pairs_per_step": 1.0, "epochs": args.epochs, "lr": 1e-3,
           "online": False}
    world = vizdoom_world(num_envs=16, steps=60, probe=2, passes=1, warm=args.warm, settings={"ec": {"ec": pre}})
    rows = []
    for label, extra in CANDIDATES.items():
        if args.candidates and label not in args.candidates:
            continue
        method = build_method(world, "ec", {"ec": extra}, seed=0)
        t = time.process_time()
        fit(method, world)
        train_ms = 1000 * (time.process_time() - t) / max(method.trained, 1)
        travel = check_travel(method, course, label)
        rows.append((label, method.heldout_accuracy, travel, train_ms, bonus_cost(method, world.train)))
        print(_row(*rows[-1]), flush=True)
    text = "\n".join([
        (f"Pre-training: 16 envs x {args.warm} random steps of the health check's start rooms, one pair "
         f"a step, {args.epochs:g} passes, Adam 1e-3, batches of 64 ({method.trained} gradient steps); "
         "one torch thread, CPU time."), "",
        "| candidate | held-out accuracy (stretches) | on the spawn walks | route | best walk | travel check | ms / gradient step | ms / agent step |",
        "|---|---:|---:|---:|---:|---|---:|---:|", *(_row(*r) for r in rows)]) + "\n"
    print(text)
    if args.out is not None:
        args.out.write_text(text)


def _row(label: str, heldout: float, tr: Travel, train_ms: float, step_ms: float) -> str:
    verdict = "pass" if tr.passed else "**fail**"
    held = f"{heldout:.3f}" if math.isfinite(heldout) else "–"
    return (f"| {label} | {held} | {tr.accuracy:.3f} | {tr.route:.3g} | {tr.walk_best:.3g} | {verdict} | "
            f"{train_ms:.1f} | {step_ms:.2f} |")


if __name__ == "__main__":
    main()
