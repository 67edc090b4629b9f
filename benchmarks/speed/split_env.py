"""``env.vectorization=split`` against ``sync``, in one process, alternating rounds.

    python benchmarks/speed/split_env.py [--env ID] [--num-envs 8] [--rounds 6]

1. env-only: random actions through both vector envs (``explab.envs.make_vector_env``);
2. training: whole updates (collect + learn) of two ``Trainer``s that differ only in
   ``env.vectorization``, for PPO with the MLP and PPO + RND with the GridCNN.

Prints steps/s (the median of the rounds) and the ratio split / sync.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from explab.config import Config, build_config
from explab.envs import make_vector_env
from explab.training import Trainer

# What docs/performance.md's numbers were measured with (explab's defaults then), so that a
# rerun measures the same thing: one layout per env, and for RND 64 warm-up steps (untimed)
# and a quarter of each batch for the predictor (unset, it is now min(1, 32 / num_envs): all of
# it at 8 envs). The mixing coefficients cost nothing and stay at their defaults.
PINNED_LAYOUT_SEED = 1
PINNED_RND = ["intrinsic.warmup_steps=64", "intrinsic.rnd.update_proportion=0.25"]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--env", default="minigrid:MiniGrid-MultiRoom-N6-v0")
    p.add_argument("--num-envs", type=int, default=8)
    p.add_argument("--rounds", type=int, default=6)
    args = p.parse_args()
    modes = ("sync", "split")
    rows = []

    envs = {m: make_vector_env(Config.for_env(id=args.env, num_envs=args.num_envs, vectorization=m,
                                              layout_seed=PINNED_LAYOUT_SEED))
            for m in modes}
    rng = np.random.default_rng(0)
    for v in envs.values():
        v.reset(seed=0)
    res: dict[str, list[float]] = {m: [] for m in modes}
    for r in range(args.rounds):
        for m in modes if r % 2 == 0 else modes[::-1]:
            actions = rng.integers(7, size=(500, args.num_envs))
            t0 = time.perf_counter()
            for a in actions:
                envs[m].step(a)
            res[m].append(actions.size / (time.perf_counter() - t0))
    rows.append(("env-only", {m: float(np.median(x)) for m, x in res.items()}))
    for v in envs.values():
        v.close()

    for encoder, method in (("mlp", "none"), ("grid_cnn", "rnd")):
        base = [f"env.id={args.env}", "minigrid.obs=symbolic", f"env.num_envs={args.num_envs}", "ppo.num_steps=128",
                f"model.encoder={encoder}", f"intrinsic.method={method}", "progress=false", "tensorboard=false",
                "eval.every_steps=0", "checkpoint_every_steps=0", "total_steps=1e12", "torch_threads=1",
                f"minigrid.layout_seed={PINNED_LAYOUT_SEED}", *PINNED_RND]
        trainers = {m: Trainer(build_config(overrides=[*base, f"env.vectorization={m}"]),
                               run_dir=Path(tempfile.mkdtemp(prefix="explab-split-")) / "r") for m in modes}
        try:
            def update(tr: Trainer) -> None:
                s0 = tr.state
                tr.collect()
                tr.learn(s0)
                tr.update_idx += 1

            for tr in trainers.values():
                if tr.intrinsic is not None:
                    tr.warmup()
                update(tr)
            res = {m: [] for m in modes}
            for r in range(args.rounds):
                for m in modes if r % 2 == 0 else modes[::-1]:
                    t0 = time.perf_counter()
                    for _ in range(2):
                        update(trainers[m])
                    res[m].append(2 * trainers[m].steps_per_update / (time.perf_counter() - t0))
            what = f"PPO{' + RND' if method == 'rnd' else ''}, {encoder}"
            rows.append((what, {m: float(np.median(x)) for m, x in res.items()}))
        finally:
            for tr in trainers.values():
                tr.close()

    print(f"`{args.env}`, {args.num_envs} envs, 1 torch thread, median of {args.rounds} alternating rounds")
    print()
    print("| what | sync steps/s | split steps/s | split / sync |")
    print("|---|---:|---:|---:|")
    for what, r in rows:
        print(f"| {what} | {r['sync']:,.0f} | {r['split']:,.0f} | {r['split'] / r['sync']:.2f} |")


if __name__ == "__main__":
    main()
