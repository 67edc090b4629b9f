"""E3B, Exploration via Elliptical Episodic Bonuses (Henaff et al. 2022).

Each env keeps the inverse of ``C = lambda I + sum_i phi_i phi_i^T`` over the features of the
observations of its episode so far; the bonus of a successor is ``phi^T C^-1 phi`` before it
joins: large where the episode has seen nothing along ``phi``'s direction, whatever the
count of the exact observation (a count over a continuous space sees everything once). The
features ``phi`` come from an encoder trained as ICM's inverse model (predict the action
from ``phi(s), phi(s')``), so they keep what the agent's actions change and drop noise they do
not; the encoder and the inverse loss are ICM's (:mod:`explab.intrinsic.icm`).

Checked against facebookresearch/e3b (``minihack/torchbeast/src/utils.py``, ``act``, and
``src/algos/e3b.py``, ``learn``): ``C^-1`` starts at ``I / ridge`` with ``ridge = 0.1``
(``--ridge``) at each episode start; per step ``u = C^-1 h``, ``b = h . u``, then the rank-one
(Sherman-Morrison) update ``C^-1 -= u u^T / (1 + b)``; the episode's first observation
joins ``C`` with no bonus (``if step == 0: b = 0``); the encoder and the inverse head (one
hidden layer of 256, ReLU) train on the inverse-dynamics loss alone, with Adam at 1e-4
(``--predictor_learning_rate``). Differences, and why:

* the MLP encoder (non-pixel observations) is ICM's with 128 features, where the reference's
  NetHack encoder has 1024: ``C^-1`` costs ``D^2`` per env in memory and per step in time
  (288 features made one seed of the bonus-health check 1.7x slower, 19 s against 11, on a
  loaded 2-core machine). Pixels get ICM's universe head, as
  the reference's ViZDoom encoder is (288 features for 42 x 42 frames);
* ``C^-1`` is float32, as the reference's; the tests check it against the inverse of ``C``
  after a long episode;
* the step that ends an episode is scored on its true final observation (the reference's env
  has reset by then), as EC's is.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from explab.config.checks import check_positive, check_range
from explab.core.optim import adam
from explab.core.rollout import Transitions
from explab.intrinsic.actions import ActionCoding
from explab.intrinsic.base import IntrinsicReward, walk_episodes
from explab.intrinsic.icm import InverseDynamics


@dataclass
class E3BConfig:
    """The ``intrinsic.e3b.`` section."""

    # lambda: C starts at lambda I each episode (the paper's and reference's 0.1).
    ridge: float = 0.1
    lr: float = 1e-4
    # Features of the MLP encoder (non-pixel observations); pixels: the conv stack's size.
    # C^-1 costs feature_dim^2 per env and step.
    feature_dim: int = 128
    # Hidden layers of the MLP encoder (non-pixel observations only).
    encoder_hidden: list[int] = field(default_factory=lambda: [256])
    # Hidden layers of the inverse model on [phi(s), phi(s')].
    hidden: list[int] = field(default_factory=lambda: [256])
    epochs: int = 1
    num_minibatches: int = 4

    def check(self, cfg: Any = None) -> None:
        check_positive({"intrinsic.e3b.ridge": self.ridge, "intrinsic.e3b.feature_dim": self.feature_dim,
                        "intrinsic.e3b.encoder_hidden": self.encoder_hidden, "intrinsic.e3b.hidden": self.hidden,
                        "intrinsic.e3b.epochs": self.epochs,
                        "intrinsic.e3b.num_minibatches": self.num_minibatches})
        check_range({"intrinsic.e3b.lr": self.lr}, 0, hint="0: an encoder that never learns")


class E3B(IntrinsicReward):
    name = "e3b"
    config_class = E3BConfig
    episodic = True
    description = "E3B (Henaff et al. 2022): elliptical episodic bonus on inverse-dynamics features"
    # the encoder; the inverse covariances are per-episode state, and start afresh
    warm_keys = ("net",)

    def __init__(
        self, obs_space: gym.Space, action_space: gym.Space, num_envs: int, cfg: E3BConfig,
        pixels: bool = False, device: str | torch.device = "cpu",
    ) -> None:
        super().__init__(obs_space, action_space, num_envs, cfg, pixels, device)
        cfg.check()
        self.actions = ActionCoding(action_space, self.device, "E3B")
        self.net = InverseDynamics(tuple(obs_space.shape), self.actions.dim, cfg.feature_dim, cfg.encoder_hidden,
                                   cfg.hidden, pixels).to(self.device)
        self.optimizer = adam(self.net.parameters(), lr=cfg.lr)
        self.rng = np.random.default_rng(int(torch.randint(0, 2**31 - 1, ()).item()))
        D = self.net.feature_dim
        self.eye = torch.eye(D, dtype=torch.float32, device=self.device) / cfg.ridge
        self.cov_inv = self.eye.repeat(num_envs, 1, 1)
        self.begun = torch.zeros(num_envs, dtype=torch.bool)

    def _join(self, cov_inv: torch.Tensor, h: torch.Tensor) -> torch.Tensor:
        """``h^T C^-1 h`` for features ``h`` ``[K, D]`` against inverses ``cov_inv``
        ``[K, D, D]``, which ``h`` then joins in place (Sherman-Morrison, as
        ``C^-1 - v v^T`` with ``v = u / sqrt(1 + b)``: one pass, no inverse ever taken)."""
        u = torch.bmm(cov_inv, h.unsqueeze(2))
        b = (h * u.squeeze(2)).sum(1)
        v = u / (1.0 + b).sqrt().view(-1, 1, 1)
        cov_inv.baddbmm_(v, v.transpose(1, 2), alpha=-1.0)
        return b

    @torch.no_grad()
    def compute(self, batch: Transitions) -> torch.Tensor:
        bonus = torch.zeros(batch.num_steps, batch.num_envs, device=self.device)
        steps = walk_episodes(batch, self.begun, self._features, self.device)
        for t, (opening, firsts, succ) in enumerate(steps):
            if opening is not None:
                fresh = self.eye.repeat(len(opening), 1, 1)
                self._join(fresh, firsts)
                self.cov_inv[opening] = fresh
            bonus[t] = self._join(self.cov_inv, succ)
        return bonus.to(batch.obs.device)

    def _features(self, obs: torch.Tensor) -> torch.Tensor:
        return self.net.features(obs, self.device)

    def update(self, batch: Transitions) -> dict[str, float]:
        loss = self.net.fit(self, self.optimizer, self.actions, batch, self.rng, self.cfg.epochs,
                            self.cfg.num_minibatches)
        return {} if loss is None else {"e3b/inverse_loss": loss}

    def state_dict(self) -> dict[str, Any]:
        return {"net": self.net.state_dict(), "optimizer": self.optimizer.state_dict(),
                "rng": self.rng.bit_generator.state, "cov_inv": self.cov_inv.clone(),
                "begun": self.begun.clone()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.net.load_state_dict(state["net"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.rng.bit_generator.state = state["rng"]
        self.cov_inv.copy_(state["cov_inv"])
        self.begun = state["begun"].clone()
