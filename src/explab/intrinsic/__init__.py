"""Intrinsic-reward methods behind one interface, looked up by name."""

from __future__ import annotations

import difflib
from typing import Any

import gymnasium as gym

from explab.errors import ConfigError
from explab.intrinsic.base import IntrinsicReward
from explab.intrinsic.rnd import RND

METHODS: dict[str, type[IntrinsicReward]] = {"rnd": RND}
INTRINSIC_METHODS = ("none", *METHODS)


def make_intrinsic(name: str, obs_space: gym.Space, action_space: gym.Space, num_envs: int, cfg: Any) -> IntrinsicReward | None:
    """``cfg`` is the whole IntrinsicConfig; each method reads its own section."""
    if name == "none":
        return None
    if name not in METHODS:
        close = difflib.get_close_matches(name, INTRINSIC_METHODS, n=1)
        hint = f" Did you mean '{close[0]}'?" if close else ""
        raise ConfigError(
            f"config key 'intrinsic.method': unknown method '{name}'.{hint} "
            f"Choices: {', '.join(INTRINSIC_METHODS)}"
        )
    cls = METHODS[name]
    return cls(obs_space, action_space, num_envs, getattr(cfg, name))


__all__ = ["INTRINSIC_METHODS", "METHODS", "RND", "IntrinsicReward", "make_intrinsic"]
