"""PPO with the clipped objective, two value streams and sequence minibatches for LSTMs."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from torch import nn

from explab.agents.base import ActorCriticLearner
from explab.agents.policy import State
from explab.core.optim import adam
from explab.core.rollout import RolloutBuffer
from explab.errors import ConfigError
from explab.registry import LEARNERS


@dataclass
class PPOConfig:
    num_steps: int = 128
    lr: float = 2.5e-4
    anneal_lr: bool = True
    gamma: float = 0.99
    gae_lambda: float = 0.95
    epochs: int = 4
    num_minibatches: int = 4
    clip_coef: float = 0.2
    clip_vloss: bool = True
    ent_coef: float = 0.01
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    norm_adv: bool = True
    target_kl: float | None = None

    def check(self, cfg: Any) -> None:
        from explab.config import check_positive

        check_positive({"ppo.num_steps": self.num_steps, "ppo.epochs": self.epochs,
                        "ppo.num_minibatches": self.num_minibatches})
        check_minibatches("ppo", self.num_minibatches, self.num_steps, cfg)


def check_minibatches(section: str, k: int, num_steps: int, cfg: Any) -> None:
    N = cfg.env.num_envs
    if cfg.model.core == "lstm":
        if N % k:
            raise ConfigError(
                f"config key '{section}.num_minibatches' ({k}) must divide env.num_envs ({N}) "
                "for an LSTM policy, which trains on whole sequences per environment"
            )
    elif (N * num_steps) % k:
        raise ConfigError(
            f"config key '{section}.num_minibatches' ({k}) must divide the batch "
            f"env.num_envs * {section}.num_steps = {N * num_steps}"
        )


@LEARNERS.register()
class PPO(ActorCriticLearner):
    """Advantages from a filled rollout, then epochs of clipped minibatch updates."""

    name = "ppo"
    config_class = PPOConfig
    description = "PPO (Schulman et al. 2017), feed-forward or model.core=lstm; Discrete or Box actions"

    def __init__(self, obs_space: gym.Space, action_space: gym.Space, cfg: Any, pixels: bool,
                 use_intrinsic: bool, int_episodic: bool = False) -> None:
        super().__init__(obs_space, action_space, cfg, pixels, use_intrinsic, int_episodic)
        self.optimizer = adam(self.policy.parameters(), lr=self.section.lr, eps=1e-5)
        self.rng = np.random.default_rng(cfg.seed)

    def _minibatches(self, T: int, N: int) -> list[tuple[slice | torch.Tensor, torch.Tensor]]:
        """Index sets into the [T, N] rollout. Feed-forward: random transitions. Recurrent:
        whole per-environment sequences, so the LSTM sees its history."""
        k = self.section.num_minibatches
        if self.policy.recurrent:
            envs = self.rng.permutation(N)
            return [(slice(None), torch.from_numpy(c)) for c in np.array_split(envs, k)]
        flat = torch.from_numpy(self.rng.permutation(T * N))
        return [(chunk // N, chunk % N) for chunk in torch.chunk(flat, k)]

    def update(self, buf: RolloutBuffer, state0: State) -> dict[str, float]:
        cfg, policy = self.section, self.policy
        T, N = buf.num_steps, buf.num_envs
        obs = buf.obs[:-1]
        starts = buf.episode_starts[:-1]
        vclip = cfg.clip_coef if cfg.clip_vloss else None
        stats: dict[str, list[torch.Tensor]] = {k: [] for k in ("pg", "v_ext", "v_int", "ent", "kl", "clip")}
        for _epoch in range(cfg.epochs):
            stop = False
            for t_idx, e_idx in self._minibatches(T, N):
                e_idx = e_idx.to(self.device)
                if policy.recurrent:
                    sel = (slice(None), e_idx)
                    state = (state0[0][:, e_idx], state0[1][:, e_idx])
                    mb_obs, mb_starts = obs[sel], starts[sel]
                else:
                    sel = (t_idx.to(self.device), e_idx)
                    state = None
                    mb_obs, mb_starts = obs[sel].unsqueeze(0), starts[sel].unsqueeze(0)
                mb_act = buf.actions[sel].reshape(*mb_obs.shape[:2], *buf.actions.shape[2:])
                logp, ent, v_ext, v_int = policy.evaluate(mb_obs, mb_act, mb_starts, state)
                shape = logp.shape
                old_logp = buf.logprobs[sel].reshape(shape)
                adv = buf.advantages[sel].reshape(shape)
                if cfg.norm_adv and adv.numel() > 1:
                    adv = (adv - adv.mean()) / (adv.std() + 1e-8)
                log_ratio = logp - old_logp
                ratio = log_ratio.exp()
                pg_loss = torch.max(
                    -adv * ratio, -adv * ratio.clamp(1 - cfg.clip_coef, 1 + cfg.clip_coef)
                ).mean()
                v_loss_ext = self.value_loss(v_ext, buf.values_ext[sel].reshape(shape), buf.returns_ext[sel].reshape(shape), vclip)
                loss = pg_loss - cfg.ent_coef * ent.mean() + cfg.vf_coef * v_loss_ext
                v_loss_int = torch.zeros((), device=self.device)
                if self.use_intrinsic:
                    v_loss_int = self.value_loss(v_int, buf.values_int[sel].reshape(shape), buf.returns_int[sel].reshape(shape), vclip)
                    loss = loss + cfg.vf_coef * v_loss_int
                self.optimizer.zero_grad(set_to_none=True)
                loss.backward()
                nn.utils.clip_grad_norm_(policy.parameters(), cfg.max_grad_norm)
                self.optimizer.step()
                with torch.no_grad():
                    kl = ((ratio - 1) - log_ratio).mean()
                    stats["pg"].append(pg_loss.detach())
                    stats["v_ext"].append(v_loss_ext.detach())
                    stats["v_int"].append(v_loss_int.detach())
                    stats["ent"].append(ent.mean().detach())
                    stats["kl"].append(kl)
                    stats["clip"].append(((ratio - 1).abs() > cfg.clip_coef).float().mean())
                if cfg.target_kl is not None and float(kl) > cfg.target_kl:
                    stop = True
                    break
            if stop:
                break
        out = {f"loss/{k}": float(torch.stack(v).mean()) for k, v in stats.items() if k in ("pg", "v_ext", "v_int", "ent")}
        out["ppo/approx_kl"] = float(torch.stack(stats["kl"]).mean())
        out["ppo/clip_frac"] = float(torch.stack(stats["clip"]).mean())
        return out

    def state_dict(self) -> dict[str, Any]:
        return {"policy": self.policy.state_dict(), "optimizer": self.optimizer.state_dict(),
                "rng": self.rng.bit_generator.state}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.policy.load_state_dict(state["policy"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.rng.bit_generator.state = state["rng"]
