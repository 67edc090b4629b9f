"""Env-only speed of the vizdoom: suite, in agent steps/s (frame_skip tics each), alternating
rounds in one process:

    python benchmarks/vizdoom_speed.py [--env vizdoom:MyWayHome-Dense] [--num-envs 8] [--rounds 6]

- raw: one bare DoomGame as the suite configures it, ``make_action`` + ``get_state`` (the
  engine's own cost, the ceiling for one core);
- env: one VizDoomEnv (the same plus the 42x42 box filter and the info);
- sync / split: ``num_envs`` envs through explab's vector envs (split: a block here and one
  in a worker on the other core).

Prints the median of the rounds and each row's ratio to raw.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from explab.config import Config
from explab.envs import make_vector_env
from explab.envs.vizdoom import ACTIONS, VizDoomEnv


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--env", default="vizdoom:MyWayHome-Dense")
    p.add_argument("--num-envs", type=int, default=8)
    p.add_argument("--rounds", type=int, default=6)
    p.add_argument("--steps", type=int, default=2000, help="agent steps per round and row")
    args = p.parse_args(argv)
    n = args.num_envs
    variant = args.env.split(":", 1)[1]
    rng = np.random.default_rng(0)

    env = VizDoomEnv(variant)
    env.reset(seed=0)
    game = env.game  # the same configured game, stepped bare for "raw"

    def raw() -> float:
        t0 = time.perf_counter()
        for a in rng.integers(4, size=args.steps):
            game.make_action(ACTIONS[a], env.frame_skip)
            if game.is_episode_finished():
                game.new_episode()
            game.get_state()
        return args.steps / (time.perf_counter() - t0)

    def single() -> float:
        t0 = time.perf_counter()
        for a in rng.integers(4, size=args.steps):
            _, _, term, trunc, _ = env.step(a)
            if term or trunc:
                env.reset()
        return args.steps / (time.perf_counter() - t0)

    vecs = {m: make_vector_env(Config.for_env(id=args.env, num_envs=n, vectorization=m), mode=m)
            for m in ("sync", "split")}
    for v in vecs.values():
        v.reset(seed=0)

    def vector(m: str) -> float:
        actions = rng.integers(4, size=(max(1, args.steps // n), n))
        t0 = time.perf_counter()
        for a in actions:
            vecs[m].step(a)
        return actions.size / (time.perf_counter() - t0)

    rows = {"raw": raw, "env": single, "sync": lambda: vector("sync"), "split": lambda: vector("split")}
    res: dict[str, list[float]] = {k: [] for k in rows}
    try:
        for r in range(args.rounds):
            for name in (list(rows) if r % 2 == 0 else list(rows)[::-1]):
                res[name].append(rows[name]())
    finally:
        env.close()
        for v in vecs.values():
            v.close()
    base = float(np.median(res["raw"]))
    print(f"{args.env}, {n} envs for sync/split, {args.rounds} rounds (median agent steps/s):")
    for name, values in res.items():
        med = float(np.median(values))
        print(f"  {name:6s} {med:8.0f}  x{med / base:.2f}   (rounds: {', '.join(f'{v:.0f}' for v in values)})")


if __name__ == "__main__":
    main()
