"""How a bonus enters a rollout: the method scores the rollout's transitions, and the raw
bonus is divided by the running std of each env's discounted intrinsic return (Burda et
al.), or, left unnormalised, scaled by the reward's own std where the extrinsic reward is
normalised, so that its weight against the reward holds."""

from __future__ import annotations

from collections.abc import Callable

import torch

from explab.core.normalize import DiscountedReturnNormalizer
from explab.core.rollout import RolloutBuffer
from explab.intrinsic.base import IntrinsicReward


def add_bonus(buf: RolloutBuffer, method: IntrinsicReward, int_norm: DiscountedReturnNormalizer,
              ext_norm: DiscountedReturnNormalizer | None, normalize: bool, episodic: bool,
              check_finite: Callable[[str, torch.Tensor], None]) -> dict[str, float]:
    """Fill ``buf.int_rewards`` and ``buf.int_valid`` from ``method``'s score of ``buf``;
    the method's metrics and the bonus's raw and normalised means."""
    bonus, metrics = method.score(buf.transitions())
    raw, valid = bonus.values, bonus.valid
    check_finite("the intrinsic bonus", raw)
    if valid is None or bool(valid.any()):
        metrics["intrinsic/raw_mean"] = float(raw.mean() if valid is None else raw[valid.bool()].mean())
    buf.int_valid = torch.ones_like(raw) if valid is None else valid.to(raw.dtype)
    if normalize:
        buf.int_rewards = int_norm(raw, valid, dones=buf.dones if episodic else None)
    else:
        buf.int_rewards = raw if valid is None else raw * valid
        if ext_norm is not None:
            # An unnormalised bonus adds to the reward as if the env paid it: it is
            # scaled by the reward's own std, so eta keeps its weight against it.
            buf.int_rewards = (buf.int_rewards / ext_norm.scale).to(raw.dtype)
    metrics["intrinsic/norm_mean"] = float(buf.int_rewards.mean())
    return metrics
