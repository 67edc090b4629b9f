"""Never Give Up's intrinsic reward (Badia et al. 2020): an episodic novelty times a lifelong
multiplier.

Episodic: each env keeps a memory of the features ``f(x)`` of its episode's observations
(emptied at each episode start; the opening observation joins with no bonus). A successor's
``k`` nearest neighbours there give ``r_ep = 1 / (sqrt(sum_i K(f, f_i)) + c)``, with the
kernel ``K = eps / (d_i^2 / d_m^2 - xi + eps)`` (``d_m^2`` the running mean of the squared
``k``-nearest distances, the difference floored at 0) and ``r_ep = 0`` where the similarity
``sqrt(sum K) + c`` exceeds ``s_max``. ``f`` is an inverse-dynamics embedding trained as
ICM's inverse model (:class:`~explab.intrinsic.icm.InverseDynamics`, as E3B's).

Lifelong: ``alpha = 1 + (err - mean(err)) / std(err)`` with ``err`` RND's error on the
successor and its running mean and std (not a min-max: the cap RLeXplore's NGU got wrong,
its issue 29), and the reward is ``r_ep * min(max(alpha, 1), L)``, ``L = 5``. RND is
explab's own (:class:`~explab.intrinsic.rnd.RND`, its keys in ``intrinsic.ngu.rnd.``), trained
beside the embedding.

Constants from the paper's Appendix F (there is no public code of the authors'): ``k = 10``,
kernel ``eps = 1e-4``, ``c = 1e-3``, cluster distance ``xi = 0.008``, ``s_max = 8``, ``L = 5``,
a 32-d embedding, Adam at 5e-4 for the embedding. Differences, and why:

* the memory holds the last ``capacity`` embeddings of the episode (a ring; 30,000 in the
  paper, which is longer than any episode here);
* ``d_m^2`` is one running mean over every env's steps, where the paper keeps one per actor;
* the step that ends an episode is scored on its true final observation, as EC's is.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
import torch

from explab.config.checks import check_positive, check_range
from explab.core.normalize import RunningMeanStd
from explab.core.optim import adam
from explab.core.precision import FP32, Precision
from explab.core.rollout import Transitions
from explab.intrinsic.actions import ActionCoding
from explab.intrinsic.base import IntrinsicReward, walk_episodes
from explab.intrinsic.icm import InverseDynamics
from explab.intrinsic.rnd import RND, RNDConfig


@dataclass
class NGURNDConfig(RNDConfig):
    """``intrinsic.ngu.rnd.``: RND's keys for NGU's lifelong multiplier."""

    section: ClassVar[str] = "intrinsic.ngu.rnd"


@dataclass
class NGUConfig:
    """The ``intrinsic.ngu.`` section."""

    # nearest neighbours in the episodic memory
    k: int = 10
    kernel_epsilon: float = 1e-4
    # xi: normalised squared distances below it count as the same place
    cluster_distance: float = 0.008
    c: float = 1e-3
    # no episodic reward where sqrt(sum K) + c exceeds this
    max_similarity: float = 8.0
    # L: the lifelong multiplier's cap
    max_multiplier: float = 5.0
    # embeddings kept per env and episode (the latest, a ring)
    capacity: int = 1000
    feature_dim: int = 32
    # Hidden layers of the MLP embedding (non-pixel observations only).
    encoder_hidden: list[int] = field(default_factory=lambda: [128])
    # Hidden layers of the inverse model on [f(x), f(x')].
    hidden: list[int] = field(default_factory=lambda: [128])
    lr: float = 5e-4
    epochs: int = 1
    num_minibatches: int = 4
    rnd: NGURNDConfig = field(default_factory=NGURNDConfig)

    def check(self, cfg: Any) -> None:
        self.rnd.check(cfg)
        check_positive({f"intrinsic.ngu.{k}": getattr(self, k) for k in (
            "k", "kernel_epsilon", "c", "max_similarity", "capacity", "feature_dim", "encoder_hidden",
            "hidden", "epochs", "num_minibatches")})
        check_range({"intrinsic.ngu.cluster_distance": self.cluster_distance}, 0)
        check_range({"intrinsic.ngu.lr": self.lr}, 0, hint="0: an embedding that never learns")
        check_range({"intrinsic.ngu.max_multiplier": self.max_multiplier}, 1,
                    hint="L caps the lifelong multiplier, which is at least 1")


class NGU(IntrinsicReward):
    name = "ngu"
    config_class = NGUConfig
    needs_warmup = True  # RND's observation normaliser
    episodic = True
    description = "Never Give Up (Badia et al. 2020): episodic kNN novelty x RND's lifelong multiplier, capped at L"
    # the embedding and RND's weights and normaliser (its state under "rnd."); the episodic
    # memories start afresh
    warm_keys = ("net", "rnd.target", "rnd.predictor", "rnd.obs_rms")

    def __init__(
        self, obs_space: gym.Space, action_space: gym.Space, num_envs: int, cfg: NGUConfig,
        pixels: bool = False, device: str | torch.device = "cpu",
    ) -> None:
        super().__init__(obs_space, action_space, num_envs, cfg, pixels, device)
        self._amp = FP32
        self.actions = ActionCoding(action_space, self.device, "NGU")
        self.net = InverseDynamics(tuple(obs_space.shape), self.actions.dim, cfg.feature_dim, cfg.encoder_hidden,
                                   cfg.hidden, pixels).to(self.device)
        self.optimizer = adam(self.net.parameters(), lr=cfg.lr)
        self.rnd = RND(obs_space, action_space, num_envs, cfg.rnd, pixels, device)
        self.rng = np.random.default_rng(int(torch.randint(0, 2**31 - 1, ()).item()))
        D = self.net.feature_dim
        self.memory = torch.zeros(num_envs, cfg.capacity, D, device=self.device)
        self.sizes = torch.zeros(num_envs, dtype=torch.long, device=self.device)
        self.added = torch.zeros(num_envs, dtype=torch.long, device=self.device)
        self.begun = torch.zeros(num_envs, dtype=torch.bool)
        self.knn_dist = RunningMeanStd(())  # d_m^2: only its mean is read
        self.err_rms = RunningMeanStd(())

    @property
    def amp(self) -> Precision:  # type: ignore[override]
        return self._amp

    @amp.setter
    def amp(self, precision: Precision) -> None:
        """The run's precision reaches the inner RND too."""
        self._amp = precision
        if hasattr(self, "rnd"):
            self.rnd.amp = precision

    def warmup(self, obs: torch.Tensor) -> None:
        self.rnd.warmup(obs)

    def _features(self, obs: torch.Tensor) -> torch.Tensor:
        return self.net.features(obs, self.device)

    def _insert(self, envs: torch.Tensor, f: torch.Tensor) -> None:
        slots = self.added[envs] % self.cfg.capacity
        self.memory[envs, slots] = f
        self.added[envs] += 1
        self.sizes[envs] = torch.clamp(self.sizes[envs] + 1, max=self.cfg.capacity)

    def _episodic(self, f: torch.Tensor) -> torch.Tensor:
        """``r_ep`` of features ``f`` ``[N, D]`` against each env's memory."""
        cfg = self.cfg
        d2 = (self.memory - f.unsqueeze(1)).pow(2).sum(-1)
        cols = torch.arange(cfg.capacity, device=self.device)
        d2 = d2.masked_fill(cols >= self.sizes.unsqueeze(1), torch.inf)
        near = d2.topk(min(cfg.k, cfg.capacity), dim=1, largest=False).values
        real = torch.isfinite(near)
        self.knn_dist.update(near[real].double())
        mean = max(float(self.knn_dist.mean), 1e-12)
        dn = (near / mean - cfg.cluster_distance).clamp(min=0)
        kernel = torch.where(real, cfg.kernel_epsilon / (dn + cfg.kernel_epsilon), torch.zeros_like(dn))
        s = kernel.sum(1).sqrt() + cfg.c
        return torch.where(s > cfg.max_similarity, torch.zeros_like(s), 1.0 / s)

    @torch.no_grad()
    def compute(self, batch: Transitions) -> torch.Tensor:
        cfg = self.cfg
        err = self.rnd.compute(batch).to(self.device)
        self.err_rms.update(err.reshape(-1))
        alpha = 1.0 + (err - float(self.err_rms.mean)) / max(float(self.err_rms.std), 1e-8)
        multiplier = alpha.clamp(1.0, cfg.max_multiplier)
        episodic = torch.zeros(batch.num_steps, batch.num_envs, device=self.device)
        steps = walk_episodes(batch, self.begun, self._features, self.device)
        for t, (opening, firsts, succ) in enumerate(steps):
            if opening is not None:
                self.sizes[opening] = 0
                self.added[opening] = 0
                self._insert(opening, firsts)
            episodic[t] = self._episodic(succ)
            self._insert(torch.arange(batch.num_envs, device=self.device), succ)
        return (episodic * multiplier).to(batch.obs.device)

    def update(self, batch: Transitions) -> dict[str, float]:
        metrics = self.rnd.update(batch)
        loss = self.net.fit(self, self.optimizer, self.actions, batch, self.rng, self.cfg.epochs,
                            self.cfg.num_minibatches)
        if loss is not None:
            metrics["ngu/inverse_loss"] = loss
        return metrics

    def state_dict(self) -> dict[str, Any]:
        return {"net": self.net.state_dict(), "optimizer": self.optimizer.state_dict(),
                **{f"rnd.{k}": v for k, v in self.rnd.state_dict().items()}, "rng": self.rng.bit_generator.state,
                "memory": self.memory.clone(), "sizes": self.sizes.clone(), "added": self.added.clone(),
                "begun": self.begun.clone(), "knn_dist": self.knn_dist.state_dict(),
                "err_rms": self.err_rms.state_dict()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.net.load_state_dict(state["net"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.rnd.load_state_dict({k[4:]: v for k, v in state.items() if k.startswith("rnd.")})
        self.rng.bit_generator.state = state["rng"]
        self.memory.copy_(state["memory"])
        self.sizes.copy_(state["sizes"])
        self.added.copy_(state["added"])
        self.begun = state["begun"].clone()
        self.knn_dist.load_state_dict(state["knn_dist"])
        self.err_rms.load_state_dict(state["err_rms"])
