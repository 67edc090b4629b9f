"""Where a trained run's RND predictor finds sequential rooms novel: the mean bonus of the four
views (one per facing) of every free cell, with both doors closed and both open.

    PYTHONPATH=src python benchmarks/diagnoses/seqrooms_bonus_map.py RUN_DIR

A diagnosis, not a benchmark: it separates a bonus that does not point at the unexplored rooms
from a learner that does not follow it. It reads the run's latest checkpoint; runs on the
symbolic views (``minigrid.obs=symbolic`` or ``full``) only.
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np
import torch

from explab.envs.minigrid import make_minigrid
from explab.errors import ExplabError
from explab.intrinsic.rnd import RND, RNDConfig
from explab.training.checkpoint import load_checkpoint


def _observe(env: gym.Env) -> np.ndarray:
    """What the env would observe in its current state: gen_obs through its obs wrappers."""
    chain = []
    while isinstance(env, gym.Wrapper):
        chain.append(env)
        env = env.env
    obs = env.unwrapped.gen_obs()
    for wrapper in reversed(chain):
        if isinstance(wrapper, gym.ObservationWrapper):
            obs = wrapper.observation(obs)
    return obs


def bonus_map(run_dir: str, doors_open: bool) -> np.ndarray:
    ck = load_checkpoint(f"{run_dir}/checkpoints/latest.pt")
    cfg = ck["config"]
    if cfg["intrinsic"]["method"] != "rnd" or cfg["minigrid"]["obs"] not in ("symbolic", "full"):
        raise ExplabError(f"{run_dir}: needs an RND run on minigrid.obs=symbolic or full")
    env = make_minigrid("MiniGrid-SequentialRooms-v0", obs=cfg["minigrid"]["obs"], layout_seed=1)
    env.reset()
    rnd = RND(env.observation_space, env.action_space, cfg["env"]["num_envs"],
              RNDConfig(**cfg["intrinsic"]["rnd"]))
    rnd.load_state_dict(ck["intrinsic"])
    base = env.unwrapped
    out = np.full((base.height, base.width), np.nan)
    for x in range(base.width):
        for y in range(base.height):
            cell = base.grid.get(x, y)
            if cell is not None and cell.type == "wall":
                continue
            views = []
            for facing in range(4):
                base.reset(seed=1)
                for dx, dy in base.door_positions:
                    base.grid.get(dx, dy).is_open = doors_open
                base.agent_pos, base.agent_dir = (x, y), facing
                views.append(_observe(env))
            out[y, x] = float(rnd.bonus(torch.from_numpy(np.stack(views))).mean())
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("run_dir")
    args = p.parse_args()
    np.set_printoptions(linewidth=200, precision=3, suppress=True)
    for doors_open in (False, True):
        print("doors open:" if doors_open else "doors closed:")
        print(bonus_map(args.run_dir, doors_open)[1:-1, 1:-1])


if __name__ == "__main__":
    main()
