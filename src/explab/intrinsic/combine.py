"""Bonuses combined: the product or the weighted sum of registered methods' bonuses.

``intrinsic.method=combine intrinsic.combine.terms=[rnd,counts]`` builds each term from its
own section (``intrinsic.rnd.``, ``intrinsic.counts.``), scores and trains each on every
rollout, and pays

* ``product`` (the default): ``prod_i b_i``, so that one term gates another (a lifelong
  novelty paid only where an episodic one is high, as NGU and NovelD's restriction do);
* ``sum``: ``sum_i w_i b_i / std_i``, each term over the running std of its raw bonus, so that
  the weights compare terms whose units differ by orders of magnitude (RND's error, a count).

A step is valid only where every term's is (SGEM's mask); the combination is episodic where
any term is, warms up where any term wants it (every term that wants one sees the same
random steps, as many per env as the most any asks for), and saves every term's state.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Literal

import gymnasium as gym
import torch
from torch import nn

from explab.core.normalize import RunningMeanStd
from explab.core.precision import Precision
from explab.core.rollout import Transitions
from explab.errors import ConfigError
from explab.intrinsic.base import Bonus, IntrinsicReward
from explab.registry import METHODS, did_you_mean


@dataclass
class CombineConfig:
    """The ``intrinsic.combine.`` section; each term's settings are in its own section."""

    # registered methods whose bonuses are combined, each with its own section's settings
    terms: list[str] = field(default_factory=lambda: ["rnd", "counts"])
    # product: prod b_i; sum: sum w_i b_i / std_i (each over its running std)
    op: Literal["product", "sum"] = "product"
    # one per term (sum only); unset: 1 each
    weights: list[float] | None = None

    def check(self, cfg: Any) -> None:
        key = "config key 'intrinsic.combine.{}'".format
        if len(self.terms) < 2:
            raise ConfigError(f"{key('terms')} needs at least two methods, got {self.terms}")
        for name in self.terms:
            if name == "combine":
                raise ConfigError(f"{key('terms')} cannot hold combine itself")
            if name not in METHODS:
                raise ConfigError(f"{key('terms')}: " + did_you_mean("intrinsic method", name, METHODS))
        if len(set(self.terms)) != len(self.terms):
            raise ConfigError(f"{key('terms')} names a method twice, {self.terms}: each has one section")
        if self.weights is not None:
            if self.op != "sum":
                raise ConfigError(f"{key('weights')} is for intrinsic.combine.op=sum, not {self.op}")
            if len(self.weights) != len(self.terms) or min(self.weights) < 0:
                raise ConfigError(f"{key('weights')} needs one weight >= 0 per term ({len(self.terms)}), "
                                  f"got {self.weights}")
        # validate checks only the active method's section: the terms' are checked here,
        # which also resolves their defaults that depend on others (RND's update_proportion)
        for name in self.terms:
            section = getattr(cfg.intrinsic, name, None)
            if section is not None and hasattr(section, "check"):
                section.check(cfg)
        self.term_sections = {name: getattr(cfg.intrinsic, name, None) for name in self.terms}


class Combine(IntrinsicReward):
    name = "combine"
    config_class = CombineConfig
    description = "a product or weighted sum of registered bonuses (intrinsic.combine.terms)"

    def __init__(
        self, obs_space: gym.Space, action_space: gym.Space, num_envs: int, cfg: CombineConfig,
        pixels: bool = False, device: str | torch.device = "cpu",
    ) -> None:
        super().__init__(obs_space, action_space, num_envs, cfg, pixels, device)
        sections = getattr(cfg, "term_sections", None)
        if sections is None:
            raise ConfigError("intrinsic.combine is unchecked: build it from a validated config "
                              "(explab.config.build_config), which gives each term its section")
        self.parts = [METHODS[name](obs_space, action_space, num_envs, sections[name], pixels=pixels, device=device)
                      for name in cfg.terms]
        self.weights = cfg.weights or [1.0] * len(self.parts)
        self.scales = [RunningMeanStd(()) for _ in self.parts]
        self.health_floors = {k: v for p in self.parts for k, v in p.health_floors.items()}

    @property
    def amp(self) -> Precision:  # type: ignore[override]
        return self.parts[0].amp

    @amp.setter
    def amp(self, precision: Precision) -> None:
        for p in self.parts:
            p.amp = precision

    @property
    def episodic(self) -> bool:  # type: ignore[override]
        return any(p.episodic for p in self.parts)

    @property
    def needs_warmup(self) -> bool:  # type: ignore[override]
        return any(p.needs_warmup for p in self.parts)

    @property
    def warmup_counts(self) -> bool:  # type: ignore[override]
        return any(p.needs_warmup and p.warmup_counts for p in self.parts)

    def warmup_steps_per_env(self, num_envs: int) -> int | None:
        wanted = [p.warmup_steps_per_env(num_envs) for p in self.parts if p.needs_warmup]
        known = [w for w in wanted if w is not None]
        return max(known) if known else None

    def warmup_rollout(self, obs: torch.Tensor, episode_starts: torch.Tensor) -> None:
        for p in self.parts:
            if p.needs_warmup:
                p.warmup_rollout(obs, episode_starts)

    def share_encoder(self, encoder: nn.Module | None) -> None:
        for p in self.parts:
            p.share_encoder(encoder)

    @property
    def bonus_floor(self) -> float:  # type: ignore[override]
        floors = [p.bonus_floor for p in self.parts]
        if self.cfg.op == "product":
            return math.prod(floors)
        return sum(w * f / s for w, f, s in zip(self.weights, floors, self._stds(), strict=True))

    def _stds(self) -> list[float]:
        return [max(float(s.std), 1e-8) if s.count >= 1 else 1.0 for s in self.scales]

    def _combine(self, bonuses: list[Bonus]) -> Bonus:
        valid = None
        for b in bonuses:
            if b.valid is not None:
                valid = b.valid if valid is None else valid * b.valid
        if self.cfg.op == "product":
            values = torch.stack([b.values.float() for b in bonuses]).prod(0)
        else:
            for b, scale in zip(bonuses, self.scales, strict=True):
                scale.update(b.values if b.valid is None else b.values[b.valid.bool()])
            values = sum(w * b.values.float() / s for w, b, s in zip(self.weights, bonuses, self._stds(), strict=True))
        return Bonus(values, valid)

    @staticmethod
    def _bonus(out: torch.Tensor | Bonus) -> Bonus:
        return out if isinstance(out, Bonus) else Bonus(out)

    def compute(self, batch: Transitions) -> Bonus:
        return self._combine([self._bonus(p.compute(batch)) for p in self.parts])

    def update(self, batch: Transitions) -> dict[str, float]:
        return {k: v for p in self.parts for k, v in p.update(batch).items()}

    def score(self, batch: Transitions) -> tuple[Bonus, dict[str, float]]:
        """Each term's own ``score`` (ICM's one pass among them), then the combination."""
        bonuses, metrics = [], {}
        for p in self.parts:
            bonus, m = p.score(batch)
            bonuses.append(bonus)
            metrics.update(m)
        return self._combine(bonuses), metrics

    def state_dict(self) -> dict[str, Any]:
        return {"parts": [p.state_dict() for p in self.parts], "scales": [s.state_dict() for s in self.scales]}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        for p, s in zip(self.parts, state["parts"], strict=True):
            p.load_state_dict(s)
        for scale, s in zip(self.scales, state["scales"], strict=True):
            scale.load_state_dict(s)
