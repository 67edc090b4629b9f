"""Env-only speed of the vizdoom: suite, in agent steps/s (frame_skip tics each), alternating
rounds in one process:

    python benchmarks/speed/vizdoom_speed.py [--env vizdoom:MyWayHome-Dense] [--num-envs 8] [--rounds 6]

- raw: one bare DoomGame as the suite configures it, ``make_action`` + ``get_state`` (the
  engine's own cost);
- env: one VizDoomEnv (the same plus the 42x42 area filter and the info);
- sync / split: ``num_envs`` envs through explab's vector envs (split: a block here and one
  in a worker on the other core);
- each again with ``+pin`` (``vizdoom.pin_cores=true``): every stepping process and its
  games' engines on one core. This process's own pin is set before each round and lifted
  after it, so the unpinned rows stay unpinned.

Prints the median and the best of the rounds, and each row's median as a ratio to raw's; on
a machine shared with other jobs the best round is the nearer to the uncontended speed.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import numpy as np

from explab.config import Config
from explab.envs import make_vector_env
from explab.envs.doom.env import ACTIONS, VizDoomEnv
from explab.envs.vector import pin_to_core, unpin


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

    singles = {}
    for pin in (False, True):
        env = VizDoomEnv(variant, core=0 if pin else None)
        env.reset(seed=0)
        singles[pin] = env
        unpin()
    vecs = {}
    for pin in (False, True):
        for m in ("sync", "split"):
            cfg = Config.for_env(id=args.env, num_envs=n, vectorization=m, pin_cores=pin)
            vecs[(m, pin)] = make_vector_env(cfg)
            vecs[(m, pin)].reset(seed=0)
            unpin()

    def raw(pin: bool) -> float:
        env = singles[pin]
        game = env.game  # the env's configured game, stepped bare
        t0 = time.perf_counter()
        for a in rng.integers(4, size=args.steps):
            game.make_action(ACTIONS[a], env.frame_skip)
            if game.is_episode_finished():
                game.new_episode()
            game.get_state()
        return args.steps / (time.perf_counter() - t0)

    def single(pin: bool) -> float:
        env = singles[pin]
        t0 = time.perf_counter()
        for a in rng.integers(4, size=args.steps):
            _, _, term, trunc, _ = env.step(a)
            if term or trunc:
                env.reset()
        return args.steps / (time.perf_counter() - t0)

    def vector(m: str, pin: bool) -> float:
        actions = rng.integers(4, size=(max(1, args.steps // n), n))
        t0 = time.perf_counter()
        for a in actions:
            vecs[(m, pin)].step(a)
        return actions.size / (time.perf_counter() - t0)

    rows: dict[str, tuple[Callable[[bool], float], bool]] = {}
    for pin in (False, True):
        tag = "+pin" if pin else ""
        rows[f"raw{tag}"] = (raw, pin)
        rows[f"env{tag}"] = (single, pin)
        rows[f"sync{tag}"] = (lambda p, m="sync": vector(m, p), pin)
        rows[f"split{tag}"] = (lambda p, m="split": vector(m, p), pin)
    res: dict[str, list[float]] = {k: [] for k in rows}
    try:
        for r in range(args.rounds):
            for name in (list(rows) if r % 2 == 0 else list(rows)[::-1]):
                fn, pin = rows[name]
                if pin:
                    pin_to_core(0)
                res[name].append(fn(pin))
                unpin()
    finally:
        for env in singles.values():
            env.close()
        for v in vecs.values():
            v.close()
    base = float(np.median(res["raw"]))
    print(f"{args.env}, {n} envs for sync/split, {args.rounds} rounds (agent steps/s):")
    print(f"  {'':10s} {'median':>8s} {'best':>8s} {'/raw':>6s}")
    for name, values in res.items():
        med = float(np.median(values))
        print(f"  {name:10s} {med:8.0f} {max(values):8.0f} {med / base:6.2f}   "
              f"(rounds: {', '.join(f'{v:.0f}' for v in values)})")


if __name__ == "__main__":
    main()
