"""The ``minigrid:`` suite: MiniGrid and BabyAI envs as explab steps them (``env``), the suite
and its section (``suite``), and what serves them: the fast symbolic view (``fast_obs``), the
batched rgb view (``atlas``), the thesis's fixed CNN (``features``), layouts for the maps
(``grid_layout``), the thesis's own grids (``thesis_grids``) and envpool's C++ backend
(``envpool_backend``, imported only when chosen)."""

from explab.envs.minigrid.env import (
           OBS_MODES,
           STATE_MODULES,
           MiniGridAdapter,
           make_minigrid,
           registered_ids,
)
from explab.envs.minigrid.suite import MiniGridConfig, MiniGridSuite, env_factory

__all__ = ["OBS_MODES", "STATE_MODULES", "MiniGridAdapter", "MiniGridConfig", "MiniGridSuite", "env_factory",
           "make_minigrid", "registered_ids"]
