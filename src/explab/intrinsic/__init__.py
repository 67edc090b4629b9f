"""Intrinsic-reward methods behind one interface, looked up by name in :data:`METHODS`.

A new bonus subclasses :class:`IntrinsicReward` and registers here (``METHODS["count"] =
Count``, or ``@METHODS.register()``); its ``config_class`` becomes ``intrinsic.<name>.``.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from explab.intrinsic.base import Bonus, IntrinsicReward
from explab.registry import METHODS


def check_method(name: str) -> None:
    if name != "none":
        METHODS.get_or_raise(name)


def make_intrinsic(
    name: str, obs_space: gym.Space, action_space: gym.Space, num_envs: int, cfg: Any,
    pixels: bool = False, device: str = "cpu",
) -> IntrinsicReward | None:
    """``cfg`` is the whole ``intrinsic.`` section; each method gets its own part."""
    check_method(name)
    if name == "none":
        return None
    cls = METHODS[name]
    section = getattr(cfg, name) if cls.config_class is not None else None
    return cls(obs_space, action_space, num_envs, section, pixels=pixels, device=device)


from explab.intrinsic.combine import Combine
from explab.intrinsic.counts import Counts
from explab.intrinsic.e3b import E3B
from explab.intrinsic.ec import EC
from explab.intrinsic.icm import ICM
from explab.intrinsic.ngu import NGU
from explab.intrinsic.noveld import NovelD
from explab.intrinsic.ride import RIDE
from explab.intrinsic.rnd import RND
from explab.intrinsic.sgem import SGEM

METHODS.setdefault("rnd", RND)
METHODS.setdefault("icm", ICM)
METHODS.setdefault("sgem", SGEM)
METHODS.setdefault("ec", EC)
METHODS.setdefault("counts", Counts)
METHODS.setdefault("noveld", NovelD)
METHODS.setdefault("e3b", E3B)
METHODS.setdefault("ride", RIDE)
METHODS.setdefault("ngu", NGU)
METHODS.setdefault("combine", Combine)

__all__ = ["E3B", "EC", "ICM", "METHODS", "NGU", "RIDE", "RND", "SGEM", "Bonus", "Combine", "Counts", "IntrinsicReward",
           "NovelD", "check_method", "make_intrinsic"]
