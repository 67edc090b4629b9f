"""PPO with the clipped objective, two value streams and sequence minibatches for LSTMs."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from torch import nn

from explab.agents.policy import ActorCritic, State
from explab.config import PPOConfig
from explab.core.advantage import gae
from explab.core.optim import adam
from explab.core.rollout import RolloutBuffer


class PPO:
    """The learner: advantages from a filled :class:`RolloutBuffer`, then epochs of minibatch
    updates. The intrinsic stream is non-episodic (Burda et al. 2018): its advantages ignore
    episode ends, and ``advantage = ext_coef * A_E + int_coef * A_I``."""

    def __init__(self, policy: ActorCritic, cfg: PPOConfig, use_intrinsic: bool, seed: int = 0) -> None:
        self.policy = policy
        self.cfg = cfg
        self.use_intrinsic = use_intrinsic
        self.optimizer = adam(policy.parameters(), lr=cfg.lr, eps=1e-5)
        self.rng = np.random.default_rng(seed)

    def set_lr_fraction(self, frac: float) -> None:
        for group in self.optimizer.param_groups:
            group["lr"] = self.cfg.lr * frac

    def compute_advantages(self, buf: RolloutBuffer, last_ext: torch.Tensor, last_int: torch.Tensor) -> None:
        cfg = self.cfg
        adv_e, buf.returns_ext = gae(
            buf.rewards, buf.values_ext, last_ext, buf.terminated, buf.truncated,
            buf.final_values_ext, cfg.gamma, cfg.gae_lambda,
        )
        buf.advantages = cfg.ext_coef * adv_e
        if self.use_intrinsic:
            never = torch.zeros_like(buf.rewards)
            adv_i, buf.returns_int = gae(
                buf.int_rewards, buf.values_int, last_int, never, never, never,
                cfg.int_gamma, cfg.gae_lambda,
            )
            buf.advantages = buf.advantages + cfg.int_coef * adv_i

    def _minibatches(self, T: int, N: int) -> list[tuple[slice | torch.Tensor, torch.Tensor]]:
        """Index sets into the [T, N] rollout. Feed-forward: random transitions. Recurrent:
        whole per-environment sequences, so the LSTM sees its history."""
        k = self.cfg.num_minibatches
        if self.policy.recurrent:
            envs = self.rng.permutation(N)
            return [(slice(None), torch.from_numpy(c)) for c in np.array_split(envs, k)]
        flat = torch.from_numpy(self.rng.permutation(T * N))
        return [(chunk // N, chunk % N) for chunk in torch.chunk(flat, k)]

    def update(self, buf: RolloutBuffer, state0: State) -> dict[str, float]:
        cfg, policy = self.cfg, self.policy
        T, N = buf.num_steps, buf.num_envs
        obs = buf.obs[:-1]
        starts = buf.episode_starts[:-1]
        stats: dict[str, list[torch.Tensor]] = {k: [] for k in ("pg", "v_ext", "v_int", "ent", "kl", "clip")}
        for _epoch in range(cfg.epochs):
            stop = False
            for t_idx, e_idx in self._minibatches(T, N):
                if policy.recurrent:
                    sel = (slice(None), e_idx)
                    state = (state0[0][:, e_idx], state0[1][:, e_idx])
                    mb_obs, mb_starts = obs[sel], starts[sel]
                else:
                    sel = (t_idx, e_idx)
                    state = None
                    mb_obs, mb_starts = obs[sel].unsqueeze(0), starts[sel].unsqueeze(0)
                mb_act = buf.actions[sel].reshape(mb_obs.shape[:2])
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
                v_loss_ext = self._value_loss(v_ext, buf.values_ext[sel].reshape(shape), buf.returns_ext[sel].reshape(shape))
                loss = pg_loss - cfg.ent_coef * ent.mean() + cfg.vf_coef * v_loss_ext
                v_loss_int = torch.zeros(())
                if self.use_intrinsic:
                    v_loss_int = self._value_loss(v_int, buf.values_int[sel].reshape(shape), buf.returns_int[sel].reshape(shape))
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

    def _value_loss(self, v: torch.Tensor, old_v: torch.Tensor, ret: torch.Tensor) -> torch.Tensor:
        if not self.cfg.clip_vloss:
            return 0.5 * ((v - ret) ** 2).mean()
        clipped = old_v + (v - old_v).clamp(-self.cfg.clip_coef, self.cfg.clip_coef)
        return 0.5 * torch.max((v - ret) ** 2, (clipped - ret) ** 2).mean()

    def state_dict(self) -> dict[str, Any]:
        return {"optimizer": self.optimizer.state_dict(), "rng": self.rng.bit_generator.state}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.optimizer.load_state_dict(state["optimizer"])
        self.rng.bit_generator.state = state["rng"]
