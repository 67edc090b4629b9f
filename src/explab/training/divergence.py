"""Divergence: a NaN or Inf in an update's metrics, in the bonus or in the weights stops the
run with a :class:`~explab.errors.DivergenceError` naming the quantity and the step, before
anything of that update is written, so the last checkpoint is the last finite one."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, NoReturn

import torch

from explab.errors import DivergenceError

if TYPE_CHECKING:
    from explab.training.trainer import Trainer


def diverged(tr: Trainer, quantity: str, value: float) -> NoReturn:
    raise DivergenceError(
        f"training diverged at step {tr.global_step}: {quantity} is {value}. Nothing of this "
        f"update was written; the last finite checkpoint is in {tr.run_dir / 'checkpoints'}. "
        "Lower the learning rate (or the bonus scale) and start again"
    )


def check_finite(tr: Trainer, what: str, x: torch.Tensor) -> None:
    """``x`` (the bonus, as :func:`~explab.training.bonus.add_bonus` checks it) is all finite."""
    if not bool(torch.isfinite(x).all()):
        diverged(tr, what, float(x[~torch.isfinite(x)].flatten()[0]))


def check_update(tr: Trainer, metrics: dict[str, float]) -> None:
    """Every metric of the update and every weight of the learner after it is finite."""
    for key, value in metrics.items():
        if not math.isfinite(value):
            diverged(tr, key, value)
    for p in tr.learner.parameters():
        if not bool(torch.isfinite(p).all()):
            diverged(tr, "the network's weights", math.nan)
