"""RIDE, Rewarding Impact-Driven Exploration (Raileanu and Rocktäschel 2020).

The bonus of a transition is its *impact*, how far it moves the agent's features,
``||phi(s') - phi(s)||``, divided by ``sqrt(N_e(s'))``, the successor's count in the episode
so far: a step that changes what the agent controls pays, and pays less each time the episode
comes back to the same place, so dithering between two states earns little. ``phi`` is ICM's
encoder trained by ICM's inverse and forward losses: this class is
:class:`~explab.intrinsic.icm.ICM` (its networks and training) with another bonus; the
episodic count is the SimHash one of :mod:`explab.intrinsic.counts`.

Checked against facebookresearch/e3b (``minihack/torchbeast/src/algos/ride.py``, ``learn``;
``src/arguments.py``): the impact is the L2 norm of the embeddings' difference
(``torch.norm(next_state_emb - state_emb, dim=2, p=2)``), times the episodic count's
``1 / sqrt(n)`` taken after the visit; the loss is ``10 x`` forward plus ``1 x`` inverse
(``--forward_loss_coef``, ``--inverse_loss_coef``), both training the embedding. Here that is
ICM's ``(1 - beta) L_I + beta L_F`` with ``beta = 10 / 11`` (the same ratio; the scale is the
learning rate's) and ``forward_trains_encoder=true``. Differences, and why:

* the forward loss is ICM's ``1/2 ||phi_hat - phi||^2`` summed over features, where the
  reference takes the norm: one loss for both methods, and its gradient does not blow up
  where the error is near zero;
* the episodic key is a SimHash code of the observation (64 bits: near-exact on MiniGrid),
  where the reference counts positions or whole observations exactly;
* the step that ends an episode is scored on its true final observation, as EC's is.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import gymnasium as gym
import torch

from explab.core.rollout import Transitions
from explab.intrinsic.base import Bonus, IntrinsicReward
from explab.intrinsic.counts import HashedCounts, check_bits
from explab.intrinsic.icm import CHUNK, ICM, ICMConfig


@dataclass
class RIDEConfig(ICMConfig):
    """The ``intrinsic.ride.`` section: ICM's keys (its losses train the features), RIDE's
    defaults for them, and the episodic count's bits."""

    section: ClassVar[str] = "intrinsic.ride"
    # The reference's 10 x forward + 1 x inverse loss, as ICM's (1 - beta) L_I + beta L_F.
    beta: float = 10.0 / 11.0
    # The reference's embedding learns from both losses.
    forward_trains_encoder: bool = True
    # SimHash bits of the episodic count's key (at most 64).
    bits: int = 64

    def check(self, cfg: Any) -> None:
        super().check(cfg)
        check_bits("intrinsic.ride.bits", self.bits)


class RIDE(ICM):
    name = "ride"
    config_class = RIDEConfig
    episodic = True
    description = "RIDE (Raileanu and Rocktäschel 2020): impact on ICM's features over sqrt of the episodic count"

    def __init__(
        self, obs_space: gym.Space, action_space: gym.Space, num_envs: int, cfg: RIDEConfig,
        pixels: bool = False, device: str | torch.device = "cpu",
    ) -> None:
        super().__init__(obs_space, action_space, num_envs, cfg, pixels, device=device)
        self.counts = HashedCounts(tuple(obs_space.shape), cfg.bits, pixels, num_envs)

    @torch.no_grad()
    def compute(self, batch: Transitions) -> torch.Tensor:
        impact = []
        for idx in torch.arange(len(batch)).split(CHUNK):
            obs, nxt, _ = self._gather(batch, idx)
            with self.amp():
                phi = self.net.encoder(torch.cat([obs, nxt]).to(self.device)).float()
            impact.append((phi[len(idx):] - phi[:len(idx)]).norm(dim=1).cpu())
        n_ep, _ = self.counts.visit(batch)
        bonus = torch.cat(impact).view(batch.num_steps, batch.num_envs) * n_ep.float().rsqrt()
        return bonus.to(batch.obs.device)

    def score(self, batch: Transitions) -> tuple[Bonus, dict[str, float]]:
        """Compute, then train (ICM's one-pass ``score`` gives ICM's bonus)."""
        return IntrinsicReward.score(self, batch)

    def state_dict(self) -> dict[str, Any]:
        return {**super().state_dict(), "counts": self.counts.state_dict()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        super().load_state_dict(state)
        self.counts.load_state_dict(state["counts"])
