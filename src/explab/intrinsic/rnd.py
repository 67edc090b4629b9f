"""Random Network Distillation (Burda et al. 2018).

The bonus of a transition is the error of a trained predictor against a fixed, random target
network on the normalised next observation: low where the agent has been often, high where
it is new.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
import torch
from torch import nn

from explab.config.checks import check_positive, check_range
from explab.core.normalize import RunningMeanStd
from explab.core.optim import adam
from explab.core.precision import fp32_out
from explab.core.rollout import Transitions
from explab.errors import ConfigError
from explab.intrinsic.base import IntrinsicReward
from explab.nets import layer_init, mlp

#: Burda et al. keep a quarter of 128 envs' samples: 32 envs' worth per update.
REFERENCE_KEPT_ENVS = 32


@dataclass
class RNDConfig:
    """The ``intrinsic.rnd.`` section."""

    lr: float = 1e-4
    hidden: list[int] = field(default_factory=lambda: [256, 256])
    embed_dim: int = 128
    # Fraction of each batch the predictor trains on, so it does not overfit too fast.
    # Unset: 32 envs' worth of each rollout (Burda et al.'s 0.25 of 128 envs), that is
    # min(1, 32 / env.num_envs): all of it with 8 envs, a quarter with 128.
    update_proportion: float | None = None
    epochs: int = 4
    num_minibatches: int = 4
    obs_clip: float = 5.0

    #: the section's name in messages: a method built on RND's keys (NovelD) names its own
    section: ClassVar[str] = "intrinsic.rnd"

    def check(self, cfg: Any) -> None:
        key = f"{self.section}.{{}}".format
        if self.update_proportion is None:
            self.update_proportion = min(1.0, REFERENCE_KEPT_ENVS / cfg.env.num_envs)
        check_range({key("update_proportion"): self.update_proportion}, 0, 1, low_open=True,
                    hint="the fraction of each batch the predictor trains on")
        check_positive({key("epochs"): self.epochs, key("num_minibatches"): self.num_minibatches,
                        key("embed_dim"): self.embed_dim, key("hidden"): self.hidden,
                        key("obs_clip"): self.obs_clip})
        check_range({key("lr"): self.lr}, 0, hint="0: a predictor that never learns")

CHUNK = 1024  # samples per forward pass when scoring a whole rollout
NORMED_BYTES = 256 * 2**20  # the most a whole normalised batch may take, kept across epochs


def _body(shape: tuple[int, ...], hidden: list[int], pixels: bool) -> tuple[nn.Module, int]:
    """Conv stack for pixels (Burda's, with leaky ReLUs), an MLP for anything else."""
    if pixels:
        h, w, c = shape
        conv = nn.Sequential(
            layer_init(nn.Conv2d(c, 32, 8, stride=4)), nn.LeakyReLU(),
            layer_init(nn.Conv2d(32, 64, 4, stride=2)), nn.LeakyReLU(),
            layer_init(nn.Conv2d(64, 64, 3, stride=1)), nn.LeakyReLU(),
            nn.Flatten(),
        )
        with torch.no_grad():
            n = conv(torch.zeros(1, c, h, w)).shape[1]
        return conv, n
    n = math.prod(shape)
    return mlp(n, hidden, act=nn.LeakyReLU), hidden[-1] if hidden else n


class RNDNet(nn.Module):
    def __init__(self, shape: tuple[int, ...], hidden: list[int], out: int, predictor: bool, pixels: bool) -> None:
        super().__init__()
        self.image = pixels
        self.body, n = _body(shape, hidden, pixels)
        if predictor:  # the predictor is a little deeper than the target, as in the paper
            w = max(hidden) if hidden else n
            self.head = nn.Sequential(
                layer_init(nn.Linear(n, w)), nn.ReLU(),
                layer_init(nn.Linear(w, w)), nn.ReLU(),
                layer_init(nn.Linear(w, out), gain=1.0),
            )
        else:
            self.head = layer_init(nn.Linear(n, out), gain=1.0)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = x.permute(0, 3, 1, 2) if self.image else x.flatten(1)
        return fp32_out(self.head, self.body(x))  # fp32 under bf16: the bonus is a difference of two


class RND(IntrinsicReward):
    name = "rnd"
    config_class = RNDConfig
    needs_warmup = True
    description = "Random Network Distillation (Burda et al. 2018)"
    warm_keys = ("target", "predictor", "obs_rms")

    def __init__(
        self, obs_space: gym.Space, action_space: gym.Space, num_envs: int, cfg: RNDConfig,
        pixels: bool = False, device: str | torch.device = "cpu",
    ) -> None:
        super().__init__(obs_space, action_space, num_envs, cfg, pixels, device)
        if cfg.update_proportion is None:  # resolved once, by RNDConfig.check
            raise ConfigError(
                f"{cfg.section}.update_proportion is unset: build RND from a validated config "
                "(explab.config.build_config, or RNDConfig.check(cfg)), or give it a value"
            )
        shape = tuple(obs_space.shape)
        self.obs_rms = RunningMeanStd(shape)
        self.target = RNDNet(shape, cfg.hidden, cfg.embed_dim, predictor=False, pixels=pixels)
        self.predictor = RNDNet(shape, cfg.hidden, cfg.embed_dim, predictor=True, pixels=pixels)
        self.target.to(self.device)
        self.predictor.to(self.device)
        for p in self.target.parameters():
            p.requires_grad_(False)
        self.optimizer = adam(self.predictor.parameters(), lr=cfg.lr)
        self.rng = np.random.default_rng(int(torch.randint(0, 2**31 - 1, ()).item()))

    def _norm(self, obs: torch.Tensor) -> torch.Tensor:
        return self.obs_rms.normalize(obs, clip=self.cfg.obs_clip)

    def warmup(self, obs: torch.Tensor) -> None:
        self.obs_rms.update(obs)

    def _error(self, obs: torch.Tensor) -> torch.Tensor:
        return self._distance(self._norm(obs).to(self.device))

    def _distance(self, x: torch.Tensor) -> torch.Tensor:
        """Squared prediction error per sample of normalised observations ``x``."""
        with self.amp():
            pred, target = self.predictor(x), self.target(x)
        return (pred - target).pow(2).mean(-1)

    @torch.no_grad()
    def bonus(self, obs: torch.Tensor) -> torch.Tensor:
        """Bonus of ``[B, ...]`` observations."""
        return self._error(obs)

    def _chunks(self, batch: Transitions) -> list[torch.Tensor]:
        """Flat index ranges small enough that normalised float copies stay small."""
        return list(torch.arange(len(batch)).split(CHUNK))

    def _normed(self, batch: Transitions) -> torch.Tensor | None:
        """The whole batch's normalised successors, or None where that copy would be big."""
        per_sample = int(np.prod(batch.obs.shape[2:])) * 4
        if len(batch) * per_sample > NORMED_BYTES:
            return None
        return torch.cat([self._norm(batch.gather_next(idx)) for idx in self._chunks(batch)])

    def compute(self, batch: Transitions) -> torch.Tensor:
        bonus = torch.cat([self.bonus(batch.gather_next(idx)).cpu() for idx in self._chunks(batch)])
        return bonus.view(batch.num_steps, batch.num_envs)

    def update(self, batch: Transitions) -> dict[str, float]:
        cfg = self.cfg
        for idx in self._chunks(batch):  # Chan's merge makes chunked updates exact
            self.obs_rms.update(batch.gather_next(idx))
        B = len(batch)
        # The statistics stay fixed while the predictor trains, so the batch is normalised
        # once, not once per epoch (with the thesis's 80 epochs that was 9 s of a
        # 98 s profile). Normalising is elementwise: the inputs are the same bits either way.
        normed = self._normed(batch) if cfg.epochs > 1 else None
        losses = []
        for _ in range(cfg.epochs):
            order = torch.from_numpy(self.rng.permutation(B))
            for idx in torch.chunk(order, cfg.num_minibatches):
                # Train on a random fraction of each minibatch so the predictor does not
                # catch up with the target too fast (Burda et al.'s update proportion). Only
                # the kept samples are run: the others would add zero gradient anyway.
                keep = torch.from_numpy(self.rng.random(len(idx)) < cfg.update_proportion)
                if not bool(keep.any()):
                    continue
                if normed is None:
                    loss = self._error(batch.gather_next(idx[keep])).mean()
                else:
                    loss = self._distance(normed[idx[keep]].to(self.device)).mean()
                self.optimizer.zero_grad(set_to_none=True)
                loss.backward()
                self.optimizer.step()
                losses.append(loss.detach())
        # A small batch or proportion may keep no sample at all: then nothing trained.
        return {"rnd/loss": float(torch.stack(losses).mean())} if losses else {}

    def state_dict(self) -> dict[str, Any]:
        return {
            "target": self.target.state_dict(),
            "predictor": self.predictor.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "obs_rms": self.obs_rms.state_dict(),
            "rng": self.rng.bit_generator.state,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.target.load_state_dict(state["target"])
        self.predictor.load_state_dict(state["predictor"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.obs_rms.load_state_dict(state["obs_rms"])
        self.rng.bit_generator.state = state["rng"]
