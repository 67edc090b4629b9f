"""Environment suites behind one id scheme, ``suite:EnvId``: a thin core (``suite``, ``probe``,
``vector``, ``workers``) and a package per built-in suite, which importing this registers
(``minigrid:``, ``gym:``, ``vizdoom:`` in ``doom``, ``arm:``, ``lab3d:``)."""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

# the suite packages import vizdoom (labmaze) and mujoco only when an env is made, so explab
# imports without them
# this order is the suites' order in the registry (and `explab list envs`'s)
# isort: off
from explab.envs import arm, gym, lab3d, minigrid, doom  # noqa: F401  (register the suites)
# isort: on
from explab.envs.suite import Suite, get_suite, split_env_id
from explab.registry import SUITES

if TYPE_CHECKING:
    import gymnasium

    from explab.config import Config


def usable_cores() -> int:
    """The cores this process may run on (its affinity mask where the OS has one)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not on Linux
        return os.cpu_count() or 1


def is_pixel_obs(cfg: Config) -> bool:
    """Whether observations are rendered images (encoders and bonus models treat them so)."""
    return get_suite(cfg).pixels(cfg)


def make_vector_env(cfg: Config, num_envs: int | None = None, mode: str | None = None) -> gymnasium.vector.VectorEnv:
    return get_suite(cfg).make_vector_env(cfg, num_envs or cfg.env.num_envs, mode)


def list_env_ids(suite: str = "minigrid", cfg: Config | None = None) -> list[str]:
    return [f"{suite}:{i}" for i in SUITES.get_or_raise(suite)().ids(cfg)]


__all__ = ["SUITES", "Suite", "get_suite", "is_pixel_obs", "list_env_ids", "make_vector_env",
           "split_env_id", "usable_cores"]
