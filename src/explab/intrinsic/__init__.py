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


def check_method(name: str) -> None:
    if name not in INTRINSIC_METHODS:
        close = difflib.get_close_matches(name, INTRINSIC_METHODS, n=1)
        hint = f" Did you mean '{close[0]}'?" if close else ""
        raise ConfigError(
            f"config key 'intrinsic.method': unknown method '{name}'.{hint} "
            f"Choices: {', '.join(INTRINSIC_METHODS)}"
        )


def make_intrinsic(
    name: str, obs_space: gym.Space, action_space: gym.Space, num_envs: int, cfg: Any, pixels: bool = False
) -> IntrinsicReward | None:
    """``cfg`` is the whole IntrinsicConfig; each method reads its own section."""
    check_method(name)
    if name == "none":
        return None
    return METHODS[name](obs_space, action_space, num_envs, getattr(cfg, name), pixels=pixels)


__all__ = ["INTRINSIC_METHODS", "METHODS", "RND", "IntrinsicReward", "check_method", "make_intrinsic"]
