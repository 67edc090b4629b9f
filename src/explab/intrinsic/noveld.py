"""NovelD (Zhang et al. 2021, "NovelD: A Simple yet Effective Exploration Criterion").

The bonus of a transition is the novelty *difference* ``max(N(s') - alpha N(s), 0)``, paid
only on the successor's first visit in the episode, ``1{N_e(s') = 1}``: crossing from the
known into the unknown pays, wandering about the unknown (where ``N(s)`` is high too) pays
less, and going back and forth pays nothing. ``N`` is RND's error: this class is
:class:`~explab.intrinsic.rnd.RND` (its networks, normaliser, warm-up and training) with
another bonus; the episodic count is the SimHash one of :mod:`explab.intrinsic.counts`.

Checked against tianjunz/NovelD (``src/algos/bebold.py``, ``learn``; ``src/arguments.py``):
``N`` is the L2 norm of the predictor's error (``torch.norm(..., p=2)``), not its square;
``alpha`` (``scale_fac``) is 0.5; the restriction is ``episode_state_count == 1``, the count
taken after the visit and emptied at each episode's end. Differences, and why:

* the episodic key is a SimHash code of the observation (64 bits: near-exact on MiniGrid),
  where the reference counts MiniGrid's full-state frame exactly; explab's observation is all
  a method sees, so a partial view is counted;
* ``N`` reads RND's whitened, clipped observation and its predictor (Burda's), where the
  reference's RND reads a learned embedding of the partial view;
* the step that ends an episode is scored on its true final observation, as in EC.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import gymnasium as gym
import torch

from explab.config.checks import check_range
from explab.core.rollout import Transitions
from explab.intrinsic.counts import HashedCounts, check_bits
from explab.intrinsic.rnd import RND, RNDConfig


@dataclass
class NovelDConfig(RNDConfig):
    """The ``intrinsic.noveld.`` section: RND's keys, and NovelD's own."""

    section: ClassVar[str] = "intrinsic.noveld"
    # bonus = max(N(s') - alpha N(s), 0) on a first visit in the episode (the paper's 0.5).
    alpha: float = 0.5
    # SimHash bits of the episodic count's key (at most 64).
    bits: int = 64

    def check(self, cfg: Any) -> None:
        super().check(cfg)
        check_range({"intrinsic.noveld.alpha": self.alpha}, 0, hint="N(s)'s weight; 0: RND's L2 error")
        check_bits("intrinsic.noveld.bits", self.bits)


class NovelD(RND):
    name = "noveld"
    config_class = NovelDConfig
    episodic = True
    description = "NovelD (Zhang et al. 2021): RND's novelty difference on first visits in the episode"

    def __init__(
        self, obs_space: gym.Space, action_space: gym.Space, num_envs: int, cfg: NovelDConfig,
        pixels: bool = False, device: str | torch.device = "cpu",
    ) -> None:
        super().__init__(obs_space, action_space, num_envs, cfg, pixels, device)
        self.counts = HashedCounts(tuple(obs_space.shape), cfg.bits, pixels, num_envs)

    def novelty(self, obs: torch.Tensor) -> torch.Tensor:
        """``N``: the L2 norm of RND's error (``bonus`` is its mean square)."""
        return (self.bonus(obs) * self.cfg.embed_dim).sqrt()

    @torch.no_grad()
    def compute(self, batch: Transitions) -> torch.Tensor:
        flat = batch.obs.reshape(len(batch), *batch.obs.shape[2:])
        chunks = self._chunks(batch)
        n_next = torch.cat([self.novelty(batch.gather_next(idx)).cpu() for idx in chunks])
        n_now = torch.cat([self.novelty(flat[idx]).cpu() for idx in chunks])
        n_ep, _ = self.counts.visit(batch)
        diff = (n_next - self.cfg.alpha * n_now).clamp(min=0).view(batch.num_steps, batch.num_envs)
        return (diff * (n_ep == 1)).to(batch.obs.device)

    def state_dict(self) -> dict[str, Any]:
        return {**super().state_dict(), "counts": self.counts.state_dict()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        super().load_state_dict(state)
        self.counts.load_state_dict(state["counts"])
