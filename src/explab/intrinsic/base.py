"""The interface every intrinsic-reward method implements.

A method sees whole rollouts as :class:`~explab.core.rollout.Transitions` (``[T, N]``
tensors). ``compute`` scores each transition with the model as it is; ``update`` then trains
the model on the same batch. The trainer calls :meth:`IntrinsicReward.process`, which does
both in that order, so a bonus can never be computed by a model that is never trained.
Scaling (by the running std of the discounted intrinsic return) happens outside, in the
trainer, so every method gets it the same way.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

import gymnasium as gym
import torch

from explab.core.rollout import Transitions


class IntrinsicReward(ABC):
    name: str = "base"
    #: Whether the trainer should feed random-action observations to :meth:`warmup` first.
    needs_warmup: bool = False

    def __init__(
        self, obs_space: gym.Space, action_space: gym.Space, num_envs: int, cfg: Any, pixels: bool = False
    ) -> None:
        """``pixels`` says whether observations are images (the env knows, not the shape)."""
        self.obs_space = obs_space
        self.pixels = pixels
        self.action_space = action_space
        self.num_envs = num_envs
        self.cfg = cfg

    def warmup(self, obs: torch.Tensor) -> None:
        """Observe ``[B, ...]`` observations before training (e.g. for normalisers)."""

    @abstractmethod
    def compute(self, batch: Transitions) -> torch.Tensor:
        """One raw bonus per transition, ``[T, N]``, without training."""

    @abstractmethod
    def update(self, batch: Transitions) -> dict[str, float]:
        """Train on the batch; returns metrics to log."""

    def process(self, batch: Transitions) -> tuple[torch.Tensor, dict[str, float]]:
        bonus = self.compute(batch)
        return bonus, self.update(batch)

    @abstractmethod
    def state_dict(self) -> dict[str, Any]: ...

    @abstractmethod
    def load_state_dict(self, state: dict[str, Any]) -> None: ...
