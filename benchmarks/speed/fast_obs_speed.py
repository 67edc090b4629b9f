"""explab.envs.minigrid.fast_obs against minigrid's own gen_obs, in alternating rounds in one process.

    PYTHONPATH=src python benchmarks/speed/fast_obs_speed.py --rounds 5

Each round times, in turn: upstream ``MiniGridEnv.gen_obs`` and the fast one over the same
recorded env states (``--calls`` calls each), then ``env.step`` with random actions through
explab's ``make_minigrid(obs="symbolic")`` with the fast gen_obs removed and kept
(``--steps`` steps each, the same actions). It prints the median microseconds per call and the
ratio upstream / fast of each; the observations of both sides are checked equal as it goes.
"""

from __future__ import annotations

import argparse
import copy
import statistics
import time

import numpy as np
from minigrid.minigrid_env import MiniGridEnv

from explab.envs.minigrid import make_minigrid
from explab.envs.minigrid.fast_obs import gen_obs as fast_gen_obs


def _states(env_id: str, n: int, seed: int) -> list[MiniGridEnv]:
    """``n`` copies of the env at the states of one random walk (episodes reset as they end)."""
    env = make_minigrid(env_id, obs="symbolic", layout_seed=None)
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    states = []
    for _ in range(n):
        _, _, term, trunc, _ = env.step(int(rng.integers(env.action_space.n)))
        if term or trunc:
            env.reset()
        states.append(copy.deepcopy(env.unwrapped))
    return states


def _time_gen_obs(fn, states: list[MiniGridEnv], calls: int) -> float:
    reps = max(1, calls // len(states))
    t0 = time.perf_counter()
    for _ in range(reps):
        for s in states:
            fn(s)
    return (time.perf_counter() - t0) / (reps * len(states)) * 1e6


def _time_steps(env, actions: np.ndarray) -> tuple[float, list[np.ndarray]]:
    env.reset(seed=0)
    first = []
    t0 = time.perf_counter()
    for i, a in enumerate(actions):
        obs, _, term, trunc, _ = env.step(int(a))
        if i < 200:
            first.append(obs)
        if term or trunc:
            env.reset()
    return (time.perf_counter() - t0) / len(actions) * 1e6, first


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--env", default="MiniGrid-SequentialRooms-v0")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--calls", type=int, default=20_000)
    ap.add_argument("--steps", type=int, default=10_000)
    args = ap.parse_args()

    states = _states(args.env, 500, seed=0)
    for s in states:
        assert np.array_equal(MiniGridEnv.gen_obs(s)["image"], fast_gen_obs(s)["image"])
    upstream_env = make_minigrid(args.env, obs="symbolic", layout_seed=None)
    del upstream_env.unwrapped.gen_obs  # back to the class's (minigrid's) gen_obs
    fast_env = make_minigrid(args.env, obs="symbolic", layout_seed=None)
    actions = np.random.default_rng(1).integers(fast_env.action_space.n, size=args.steps)

    times: dict[str, list[float]] = {k: [] for k in ("obs_up", "obs_fast", "step_up", "step_fast")}
    for r in range(args.rounds):
        times["obs_up"].append(_time_gen_obs(MiniGridEnv.gen_obs, states, args.calls))
        times["obs_fast"].append(_time_gen_obs(fast_gen_obs, states, args.calls))
        t_up, o_up = _time_steps(upstream_env, actions)
        t_fast, o_fast = _time_steps(fast_env, actions)
        assert all(np.array_equal(a, b) for a, b in zip(o_up, o_fast))
        times["step_up"].append(t_up)
        times["step_fast"].append(t_fast)
        print(f"round {r + 1}: gen_obs {times['obs_up'][-1]:.1f} / {times['obs_fast'][-1]:.1f} us, "
              f"step {t_up:.1f} / {t_fast:.1f} us (upstream / fast)", flush=True)
    med = {k: statistics.median(v) for k, v in times.items()}
    print(f"\n{args.env}, medians of {args.rounds} rounds:")
    print(f"  gen_obs   upstream {med['obs_up']:7.1f} us  fast {med['obs_fast']:6.1f} us  "
          f"x{med['obs_up'] / med['obs_fast']:.2f}")
    print(f"  env.step  upstream {med['step_up']:7.1f} us  fast {med['step_fast']:6.1f} us  "
          f"x{med['step_up'] / med['step_fast']:.2f}")
    ratios = [u / f for u, f in zip(times["step_up"], times["step_fast"])]
    print(f"  per-round step ratios: {', '.join(f'{x:.2f}' for x in ratios)}")


if __name__ == "__main__":
    main()
