"""PPO with the clipped objective, two value streams and sequence minibatches for LSTMs.

Two ways to update, from the same loss code:

* joint (the default): one loss, policy and value terms together, for ``epochs`` passes of
  ``num_minibatches`` minibatches (CleanRL's and Burda et al.'s PPO);
* actor, then critic (``ppo.critic_epochs`` set, which needs ``model.separate_critic``): the
  actor's passes first, stopped early by the KL, then the critic's own passes over minibatches
  of their own, as OpenAI Spinning Up fits V after pi. With ``num_minibatches=1`` each pass is
  one full-batch step, so ``epochs=80 critic_epochs=80`` is Spinning Up's 80 + 80 iterations.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal

import gymnasium as gym
import numpy as np
import torch
from torch import nn

from explab.agents.base import ActorCriticLearner
from explab.agents.policy import State
from explab.config.checks import check_positive, check_range, check_unit
from explab.core.optim import make_optimizer
from explab.core.rollout import RolloutBuffer
from explab.errors import ConfigError
from explab.registry import LEARNERS


@dataclass
class PPOConfig:
    """The ``ppo.`` section (CleanRL's defaults)."""

    # Rollout length: steps per env collected before each update.
    num_steps: int = 128
    # Adam's (or RMSprop's) learning rate; 0 trains nothing.
    lr: float = 2.5e-4
    # Decay the learning rate linearly to 0 over total_steps.
    anneal_lr: bool = True
    # Discount of the extrinsic return.
    gamma: float = 0.99
    # GAE's lambda (1: Monte Carlo returns, 0: one-step TD).
    gae_lambda: float = 0.95
    # Passes over each rollout.
    epochs: int = 4
    # Minibatches per pass; they must divide num_envs * num_steps (num_envs for an LSTM).
    num_minibatches: int = 4
    # The surrogate's clip range: the probability ratio is kept within 1 +- clip_coef.
    clip_coef: float = 0.2
    # Clip the value losses around the rollout's values by clip_coef too.
    clip_vloss: bool = True
    # Weight of the entropy bonus.
    ent_coef: float = 0.01
    # Weight of the value losses.
    vf_coef: float = 0.5
    # None: no clipping (Spinning Up clips nothing). Each optimiser clips its own parameters.
    max_grad_norm: float | None = 0.5
    # Normalise each minibatch's advantages to mean 0, std 1.
    norm_adv: bool = True
    # Stop the actor's passes once a minibatch's approximate KL to the rollout's policy
    # exceeds kl_stop_factor * target_kl (Spinning Up: 1.5 x 0.01). Joint updates stop after
    # that minibatch's step; actor-then-critic ones before it, as Spinning Up does.
    target_kl: float | None = None
    # The multiple of target_kl at which the actor's passes stop.
    kl_stop_factor: float = 1.0
    # A separate critic's own Adam at this rate (Spinning Up: 1e-3 beside the actor's 3e-4);
    # needs model.separate_critic. Unset: one Adam over everything at ppo.lr.
    critic_lr: float | None = None
    # Set: the critic's own passes, after the actor's (see the module docstring); needs
    # model.separate_critic. Unset: the value loss trains with the policy loss.
    critic_epochs: int | None = None
    # Adam (CleanRL's, eps 1e-5) or RMSprop (alpha 0.99, eps 1e-5; the arm report's Table 1).
    optimizer: Literal["adam", "rmsprop"] = "adam"

    def check(self, cfg: Any) -> None:
        check_positive({"ppo.num_steps": self.num_steps, "ppo.epochs": self.epochs,
                        "ppo.num_minibatches": self.num_minibatches, "ppo.clip_coef": self.clip_coef,
                        "ppo.kl_stop_factor": self.kl_stop_factor, "ppo.target_kl": self.target_kl,
                        "ppo.critic_epochs": self.critic_epochs,
                        "ppo.max_grad_norm": self.max_grad_norm})
        check_range({"ppo.lr": self.lr, "ppo.critic_lr": self.critic_lr}, 0, hint="0 trains nothing")
        check_range({"ppo.ent_coef": self.ent_coef, "ppo.vf_coef": self.vf_coef}, 0)
        check_unit({"ppo.gamma": self.gamma, "ppo.gae_lambda": self.gae_lambda})
        check_minibatches("ppo", self.num_minibatches, self.num_steps, cfg)
        for key, value in (("critic_lr", self.critic_lr), ("critic_epochs", self.critic_epochs)):
            if value is not None and not cfg.model.separate_critic:
                raise ConfigError(
                    f"config key 'ppo.{key}' needs model.separate_critic=true: with a shared "
                    "encoder the critic has no parameters of its own to train apart from the actor"
                )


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


@dataclass
class _Minibatch:
    """One minibatch's slice of the rollout, shaped [T, B] (T = 1 for shuffled transitions)."""

    obs: torch.Tensor
    starts: torch.Tensor
    actions: torch.Tensor
    state: State
    sel: tuple[Any, torch.Tensor]
    shape: torch.Size


# A minibatch's loss and, for the actor's passes, its approximate KL (None: no KL to stop on).
LossFn = Callable[[RolloutBuffer, _Minibatch], tuple[torch.Tensor, torch.Tensor | None]]


@LEARNERS.register()
class PPO(ActorCriticLearner):
    """Advantages from a filled rollout, then epochs of clipped minibatch updates."""

    name = "ppo"
    config_class = PPOConfig
    description = "PPO (Schulman et al. 2017), feed-forward or model.core=lstm; Discrete or Box actions"

    def __init__(self, obs_space: gym.Space, action_space: gym.Space, cfg: Any, pixels: bool,
                 use_intrinsic: bool, int_episodic: bool = False) -> None:
        super().__init__(obs_space, action_space, cfg, pixels, use_intrinsic, int_episodic)
        sec = self.section
        self.critic_optimizer: torch.optim.Optimizer | None = None
        if sec.critic_lr is None:
            self.optimizer = make_optimizer(sec.optimizer, self.policy.trainable_parameters(), sec.lr)
        else:
            self.optimizer = make_optimizer(sec.optimizer, self.policy.actor_parameters(), sec.lr)
            self.critic_optimizer = make_optimizer(sec.optimizer, self.policy.critic_parameters(), sec.critic_lr)
        self.rng = np.random.default_rng(cfg.seed)
        self._stats: dict[str, list[torch.Tensor]] = {}

    def scheduled_optimizers(self) -> list[tuple[torch.optim.Optimizer, float]]:
        out = super().scheduled_optimizers()
        if self.critic_optimizer is not None:
            out.append((self.critic_optimizer, self.section.critic_lr))
        return out

    def _minibatches(self, T: int, N: int) -> list[tuple[slice | torch.Tensor, torch.Tensor]]:
        """Index sets into the [T, N] rollout. Feed-forward: random transitions. Recurrent:
        whole per-environment sequences, so the LSTM sees its history."""
        k = self.section.num_minibatches
        if self.policy.recurrent:
            envs = self.rng.permutation(N)
            return [(slice(None), torch.from_numpy(c)) for c in np.array_split(envs, k)]
        flat = torch.from_numpy(self.rng.permutation(T * N))
        return [(chunk // N, chunk % N) for chunk in torch.chunk(flat, k)]

    def _slice(self, buf: RolloutBuffer, state0: State, t_idx: slice | torch.Tensor,
               e_idx: torch.Tensor) -> _Minibatch:
        e_idx = e_idx.to(self.device)
        obs, starts = buf.obs[:-1], buf.episode_starts[:-1]
        if self.policy.recurrent:
            sel: tuple[Any, torch.Tensor] = (slice(None), e_idx)
            assert state0 is not None
            state: State = (state0[0][:, e_idx], state0[1][:, e_idx])
            mb_obs, mb_starts = obs[sel], starts[sel]
        else:
            assert isinstance(t_idx, torch.Tensor)
            sel = (t_idx.to(self.device), e_idx)
            state = None
            mb_obs, mb_starts = obs[sel].unsqueeze(0), starts[sel].unsqueeze(0)
        shape = mb_obs.shape[:2]
        actions = buf.actions[sel].reshape(*shape, *buf.actions.shape[2:])
        return _Minibatch(mb_obs, mb_starts, actions, state, sel, shape)

    # The two losses every update is made of.

    def _policy_loss(self, buf: RolloutBuffer, mb: _Minibatch, logp: torch.Tensor,
                     ent: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The clipped surrogate minus the entropy bonus, and the approximate KL (the
        low-variance ``(r - 1) - log r`` estimator); statistics go to ``self._stats``."""
        cfg = self.section
        old_logp = buf.logprobs[mb.sel].reshape(mb.shape)
        adv = buf.advantages[mb.sel].reshape(mb.shape)
        if cfg.norm_adv and adv.numel() > 1:
            adv = (adv - adv.mean()) / (adv.std() + 1e-8)
        log_ratio = logp - old_logp
        ratio = log_ratio.exp()
        pg_loss = torch.max(
            -adv * ratio, -adv * ratio.clamp(1 - cfg.clip_coef, 1 + cfg.clip_coef)
        ).mean()
        with torch.no_grad():
            kl = ((ratio - 1) - log_ratio).mean()
            self._stats["pg"].append(pg_loss.detach())
            self._stats["ent"].append(ent.mean().detach())
            self._stats["kl"].append(kl)
            self._stats["clip"].append(((ratio - 1).abs() > cfg.clip_coef).float().mean())
        return pg_loss - cfg.ent_coef * ent.mean(), kl

    def _add_value_loss(self, loss: torch.Tensor | float, buf: RolloutBuffer, mb: _Minibatch,
                        v_ext: torch.Tensor, v_int: torch.Tensor) -> torch.Tensor:
        """``loss`` plus ``vf_coef`` times each value stream's loss (V_I's only with a bonus),
        clipped around the rollout's values when ``clip_vloss``."""
        cfg = self.section
        vclip = cfg.clip_coef if cfg.clip_vloss else None
        sel, shape = mb.sel, mb.shape
        v_loss_ext = self.value_loss(v_ext, buf.values_ext[sel].reshape(shape), buf.returns_ext[sel].reshape(shape), vclip)
        loss = loss + cfg.vf_coef * v_loss_ext
        v_loss_int = torch.zeros((), device=self.device)
        if self.use_intrinsic:
            v_loss_int = self.value_loss(v_int, buf.values_int[sel].reshape(shape), buf.returns_int[sel].reshape(shape), vclip)
            loss = loss + cfg.vf_coef * v_loss_int
        self._stats["v_ext"].append(v_loss_ext.detach())
        self._stats["v_int"].append(v_loss_int.detach())
        assert isinstance(loss, torch.Tensor)
        return loss

    def _joint_loss(self, buf: RolloutBuffer, mb: _Minibatch) -> tuple[torch.Tensor, torch.Tensor | None]:
        logp, ent, v_ext, v_int = self.policy.evaluate(mb.obs, mb.actions, mb.starts, mb.state)
        loss, kl = self._policy_loss(buf, mb, logp, ent)
        return self._add_value_loss(loss, buf, mb, v_ext, v_int), kl

    def _actor_loss(self, buf: RolloutBuffer, mb: _Minibatch) -> tuple[torch.Tensor, torch.Tensor | None]:
        logp, ent = self.policy.evaluate_actor(mb.obs, mb.actions, mb.starts, mb.state)
        return self._policy_loss(buf, mb, logp, ent)

    def _critic_loss(self, buf: RolloutBuffer, mb: _Minibatch) -> tuple[torch.Tensor, torch.Tensor | None]:
        v_ext, v_int = self.policy.evaluate_values(mb.obs, mb.starts, mb.state)
        return self._add_value_loss(0.0, buf, mb, v_ext, v_int), None

    def _step(self, loss: torch.Tensor, optimizers: list[torch.optim.Optimizer]) -> None:
        max_norm = self.section.max_grad_norm
        for opt in optimizers:
            opt.zero_grad(set_to_none=True)
        loss.backward()
        for opt in optimizers:
            # the norm before clipping (inf: measured, not clipped), logged as its largest
            # over the update: one outsized step is what opens a policy collapse
            norm = nn.utils.clip_grad_norm_([p for g in opt.param_groups for p in g["params"]],
                                            math.inf if max_norm is None else max_norm)
            self._stats["grad_norm"].append(norm.detach())
            opt.step()

    def _passes(self, buf: RolloutBuffer, state0: State, epochs: int, loss_fn: LossFn,
                optimizers: list[torch.optim.Optimizer], kl_limit: float | None,
                stop_before: bool) -> int:
        """``epochs`` passes of minibatch steps; returns the number of steps taken. Once a
        minibatch's KL exceeds ``kl_limit`` it stops, before that minibatch's step if
        ``stop_before``, else after it."""
        steps = 0
        for _epoch in range(epochs):
            for t_idx, e_idx in self._minibatches(buf.num_steps, buf.num_envs):
                with self.amp():  # bf16 autocast for the network's passes (precision=)
                    loss, kl = loss_fn(buf, self._slice(buf, state0, t_idx, e_idx))
                over = kl_limit is not None and kl is not None and float(kl) > kl_limit
                if over and stop_before:
                    return steps
                self._step(loss, optimizers)
                steps += 1
                if over:
                    return steps
        return steps

    def update(self, buf: RolloutBuffer, state0: State) -> dict[str, float]:
        cfg = self.section
        self._stats = {k: [] for k in ("pg", "v_ext", "v_int", "ent", "kl", "clip", "grad_norm")}
        kl_limit = None if cfg.target_kl is None else cfg.kl_stop_factor * cfg.target_kl
        out: dict[str, float] = {}
        if cfg.critic_epochs is None:
            optimizers = [self.optimizer] if self.critic_optimizer is None else [self.optimizer, self.critic_optimizer]
            actor_iters = self._passes(buf, state0, cfg.epochs, self._joint_loss, optimizers, kl_limit, False)
        else:
            actor_iters = self._passes(buf, state0, cfg.epochs, self._actor_loss, [self.optimizer], kl_limit, True)
            critic_opt = self.optimizer if self.critic_optimizer is None else self.critic_optimizer
            out["ppo/critic_iters"] = float(
                self._passes(buf, state0, cfg.critic_epochs, self._critic_loss, [critic_opt], None, False))
        stats = self._stats
        out.update({f"loss/{k}": float(torch.stack(v).mean()) for k, v in stats.items() if k in ("pg", "v_ext", "v_int", "ent")})
        out["ppo/approx_kl"] = float(torch.stack(stats["kl"]).mean())
        out["ppo/clip_frac"] = float(torch.stack(stats["clip"]).mean())
        out["ppo/actor_iters"] = float(actor_iters)
        if stats["grad_norm"]:
            out["ppo/grad_norm"] = float(torch.stack(stats["grad_norm"]).max())
        return out

    def state_dict(self) -> dict[str, Any]:
        state = {"policy": self.policy.state_dict(), "optimizer": self.optimizer.state_dict(),
                 "rng": self.rng.bit_generator.state}
        if self.critic_optimizer is not None:
            state["critic_optimizer"] = self.critic_optimizer.state_dict()
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.policy.load_state_dict(state["policy"])
        self.optimizer.load_state_dict(state["optimizer"])
        if self.critic_optimizer is not None:
            self.critic_optimizer.load_state_dict(state["critic_optimizer"])
        self.rng.bit_generator.state = state["rng"]
