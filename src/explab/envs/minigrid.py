"""Gymnasium MiniGrid as an explab suite: observation modes, fixed layouts, positions, state."""

from __future__ import annotations

import pickle
from typing import Any

import gymnasium as gym
import numpy as np

OBS_MODES = ("symbolic", "rgb", "full", "full_rgb")


def registered_ids() -> list[str]:
    import minigrid  # noqa: F401  (registers the MiniGrid-* ids)

    return sorted(k for k in gym.registry if k.startswith(("MiniGrid-", "BabyAI-")))


class MiniGridAdapter(gym.Wrapper):
    """Adds what exploration research needs on top of a MiniGrid env.

    - ``layout_seed`` resets every episode with one seed, so the layout never changes.
    - ``info["agent_pos"]`` is the agent's cell after every reset and step.
    - ``info["is_success"]`` marks an episode that ended by reaching the goal (reward > 0).
    - ``state`` pickles the whole inner env, which makes an interrupted run resume exactly.
    """

    def __init__(self, env: gym.Env, layout_seed: int | None) -> None:
        super().__init__(env)
        self.layout_seed = layout_seed

    def _pos(self) -> np.ndarray:
        return np.asarray(self.env.unwrapped.agent_pos, dtype=np.int64)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[Any, dict]:
        if self.layout_seed is not None:
            seed = self.layout_seed
        obs, info = self.env.reset(seed=seed, options=options)
        info["agent_pos"] = self._pos()
        return obs, info

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        info["agent_pos"] = self._pos()
        if terminated or truncated:
            info["is_success"] = bool(terminated and reward > 0)
        return obs, float(reward), terminated, truncated, info

    @property
    def state(self) -> bytes:
        return pickle.dumps(self.env)

    @state.setter
    def state(self, blob: bytes) -> None:
        # A checkpoint may come from anywhere: unpickle with an allowlist, so a crafted blob
        # is refused (CheckpointError naming the global) instead of running its code.
        from explab.core.safe_pickle import MINIGRID_MODULES, safe_loads
        from explab.errors import CheckpointError

        env = safe_loads(blob, MINIGRID_MODULES)
        if not isinstance(env, gym.Env):
            raise CheckpointError(f"a saved env state holds a {type(env).__name__}, not a Gymnasium env")
        self.env = env

    def layout(self, tile_size: int = 16) -> dict[str, Any]:
        """The current layout: walls, start, goal and a top-down picture, for exploration maps."""
        from collections import deque

        from minigrid.core.world_object import Goal, Lava, Wall

        base = self.env.unwrapped
        grid = base.grid
        blocked = np.zeros((grid.width, grid.height), dtype=bool)
        goals = []
        for x in range(grid.width):
            for y in range(grid.height):
                cell = grid.get(x, y)
                blocked[x, y] = isinstance(cell, (Wall, Lava))
                if isinstance(cell, Goal):
                    goals.append((x, y))
        # Cells reachable from the start when doors open and objects can be picked up.
        start = tuple(int(v) for v in base.agent_pos)
        reachable = np.zeros_like(blocked)
        reachable[start] = True
        frontier = deque([start])
        while frontier:
            x, y = frontier.popleft()
            for nx, ny in ((x + 1, y), (x - 1, y), (x, y + 1), (x, y - 1)):
                if 0 <= nx < grid.width and 0 <= ny < grid.height and not blocked[nx, ny] and not reachable[nx, ny]:
                    reachable[nx, ny] = True
                    frontier.append((nx, ny))
        image = grid.render(tile_size, agent_pos=(-1, -1), agent_dir=None)
        return {
            "reachable": reachable,
            "start": start,
            "goals": goals,
            "image": image,
            "tile_size": tile_size,
        }


def make_minigrid(
    env_id: str,
    obs: str = "symbolic",
    layout_seed: int | None = 1,
    max_episode_steps: int | None = None,
    tile_size: int = 8,
) -> gym.Env:
    import minigrid  # noqa: F401
    from minigrid.wrappers import (
        FullyObsWrapper,
        ImgObsWrapper,
        RGBImgObsWrapper,
        RGBImgPartialObsWrapper,
    )

    kwargs = {} if max_episode_steps is None else {"max_steps": max_episode_steps}
    env = gym.make(env_id, **kwargs)
    if obs == "rgb":
        env = RGBImgPartialObsWrapper(env, tile_size=tile_size)
    elif obs == "full":
        env = FullyObsWrapper(env)
    elif obs == "full_rgb":
        env = RGBImgObsWrapper(env, tile_size=tile_size)
    env = ImgObsWrapper(env)
    return MiniGridAdapter(env, layout_seed=layout_seed)
