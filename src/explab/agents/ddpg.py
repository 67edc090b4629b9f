"""DDPG (Lillicrap et al. 2015), as the arm report (§2.2.1, Table 1) uses it for continuous control.

A deterministic actor ``pi(s)`` (tanh, scaled to the Box) and a critic ``Q(s, a)``, each with a
slowly following target copy. Acting adds exploration noise (Ornstein-Uhlenbeck by default)
to ``pi(s)``; the first ``learning_starts`` env steps act uniformly at random instead. Each
collected segment goes into a :class:`ReplayBuffer`, then every gradient step

1. fits the critic to ``r + gamma (1 - terminated) Q'(s', pi'(s'))`` (mean squared error),
   with ``r = ext_coef r_E + int_coef r_I`` when an intrinsic method is on; a truncated
   transition bootstraps from its true final observation,
2. moves the actor up ``Q(s, pi(s))``,
3. moves both targets a fraction ``tau`` of the way to their online networks.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any, Literal

import gymnasium as gym
import numpy as np
import torch
from torch import nn

from explab.agents.base import Extras, Learner
from explab.agents.policy import State
from explab.config.checks import check_positive, check_range, check_unit
from explab.core.noise import make_noise
from explab.core.optim import adam, rmsprop
from explab.core.replay import ReplayBuffer
from explab.core.rollout import RolloutBuffer
from explab.errors import ConfigError
from explab.registry import LEARNERS


@dataclass
class DDPGConfig:
    # Steps per env collected between training phases; with gradient_steps unset, each
    # segment is followed by as many gradient steps as it holds transitions (Spinning Up's
    # update_every: the updates-to-data ratio stays 1 whatever num_steps is).
    num_steps: int = 1
    # Gradient steps after each segment (unset: as many as it collected transitions).
    gradient_steps: int | None = None
    # Table 1: RMSProp at 3e-4 for both networks. The actor's learning rate.
    actor_lr: float = 3e-4
    # The critic's learning rate.
    critic_lr: float = 3e-4
    # The optimiser of both networks: RMSprop (Table 1) or Adam.
    optimizer: Literal["rmsprop", "adam"] = "rmsprop"
    # Discount of the return the critic estimates.
    gamma: float = 0.99
    # Table 1: tau_Q = tau_pi = 0.001.
    tau: float = 0.001
    # Smaller than the usual 1e6: the replay is saved in every checkpoint.
    buffer_size: int = 200_000
    # Transitions per gradient step.
    batch_size: int = 64
    # Table 1's warm-up: uniformly random actions for this many env steps (all envs counted),
    # stored in the replay; no gradient step before.
    learning_starts: int = 10_000
    # Table 1: [200, 200] for pi(s) and Q(s, a).
    hidden: list[int] = field(default_factory=lambda: [200, 200])
    # Exploration noise on the actor's actions: Ornstein-Uhlenbeck (reset at episode
    # starts), Gaussian, or none.
    noise: Literal["ou", "gaussian", "none"] = "ou"
    # In units of the action half-range (high - low) / 2.
    noise_sigma: float = 0.2
    # The OU process's pull towards its mean.
    noise_theta: float = 0.15
    # The OU process's time step.
    noise_dt: float = 1e-2
    # Clip each network's gradient norm to this (unset: no clipping).
    max_grad_norm: float | None = None

    def check(self, cfg: Any) -> None:
        check_positive({"ddpg.num_steps": self.num_steps, "ddpg.gradient_steps": self.gradient_steps,
                        "ddpg.batch_size": self.batch_size, "ddpg.buffer_size": self.buffer_size,
                        "ddpg.max_grad_norm": self.max_grad_norm, "ddpg.noise_theta": self.noise_theta,
                        "ddpg.noise_dt": self.noise_dt, "ddpg.hidden": self.hidden})
        check_range({"ddpg.actor_lr": self.actor_lr, "ddpg.critic_lr": self.critic_lr,
                     "ddpg.noise_sigma": self.noise_sigma, "ddpg.learning_starts": self.learning_starts}, 0)
        check_range({"ddpg.tau": self.tau}, 0, 1, low_open=True, hint="1: hard copies")
        check_unit({"ddpg.gamma": self.gamma})
        if self.buffer_size < cfg.env.num_envs * self.num_steps:
            raise ConfigError(
                f"config key 'ddpg.buffer_size' ({self.buffer_size}) must hold at least one "
                f"collected segment, env.num_envs * ddpg.num_steps = {cfg.env.num_envs * self.num_steps}"
            )
        if not self.hidden:
            raise ConfigError("config key 'ddpg.hidden' must be a non-empty list of positive sizes, got []")
        if self.noise == "ou" and self.noise_theta * self.noise_dt >= 1.0:
            raise ConfigError(
                f"config keys 'ddpg.noise_theta' * 'ddpg.noise_dt' must be below 1 (the OU "
                f"process would overshoot its mean each step), got {self.noise_theta * self.noise_dt}"
            )
        if cfg.model.core != "ff":
            raise ConfigError("config key 'model.core': ddpg takes feed-forward networks (model.core=ff)")


def _mlp(in_dim: int, hidden: list[int], out_dim: int) -> nn.Sequential:
    """ReLU MLP with torch's default fan-in uniform init (Lillicrap et al.'s) and a last layer
    drawn from U(-3e-3, 3e-3), so the first actions and Q-values are near zero."""
    layers: list[nn.Module] = []
    d = in_dim
    for h in hidden:
        layers += [nn.Linear(d, h), nn.ReLU()]
        d = h
    last = nn.Linear(d, out_dim)
    nn.init.uniform_(last.weight, -3e-3, 3e-3)
    nn.init.uniform_(last.bias, -3e-3, 3e-3)
    return nn.Sequential(*layers, last)


class Actor(nn.Module):
    """``pi(s)`` in the Box: ``bias + scale * tanh(net(s))``."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: list[int], scale: torch.Tensor,
                 bias: torch.Tensor) -> None:
        super().__init__()
        self.net = _mlp(obs_dim, hidden, act_dim)
        self.register_buffer("scale", scale)
        self.register_buffer("bias", bias)

    def unit(self, obs: torch.Tensor) -> torch.Tensor:
        """The action in [-1, 1]^A, before scaling."""
        return torch.tanh(self.net(obs.flatten(1).float()))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.addcmul(self.bias, self.unit(obs), self.scale)


class Critic(nn.Module):
    """``Q(s, a)`` on ``[s, a]``, the action first brought back to [-1, 1] so that a wide Box
    (the seed's bound of 20) does not dwarf the observation."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: list[int], scale: torch.Tensor,
                 bias: torch.Tensor) -> None:
        super().__init__()
        self.net = _mlp(obs_dim + act_dim, hidden, 1)
        self.register_buffer("inv_scale", 1.0 / scale)
        self.register_buffer("bias", bias)

    def forward(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        a = (action - self.bias) * self.inv_scale
        return self.net(torch.cat([obs.flatten(1).float(), a], dim=1)).squeeze(-1)


def soft_update(target: list[torch.Tensor], online: list[torch.Tensor], tau: float) -> None:
    """``theta' <- tau theta + (1 - tau) theta'`` for every pair, in one foreach kernel."""
    torch._foreach_lerp_(target, online, tau)


@LEARNERS.register()
class DDPG(Learner):
    name = "ddpg"
    config_class = DDPGConfig
    description = "DDPG: deterministic actor, Q critic, soft targets, OU noise (Box actions)"
    warm_keys = ("actor", "critic", "actor_target", "critic_target")

    def __init__(self, obs_space: gym.Space, action_space: gym.Space, cfg: Any, pixels: bool,
                 use_intrinsic: bool, int_episodic: bool = False) -> None:
        super().__init__(obs_space, action_space, cfg, pixels, use_intrinsic, int_episodic)
        if not isinstance(action_space, gym.spaces.Box):
            raise ConfigError(f"algo=ddpg needs Box actions; {cfg.env.id} has {action_space}. Use algo=dqn or ppo")
        if not (np.isfinite(action_space.low).all() and np.isfinite(action_space.high).all()):
            raise ConfigError(f"algo=ddpg needs a bounded Box to scale its tanh actor to; {cfg.env.id} has {action_space}")
        if pixels:
            raise ConfigError(f"algo=ddpg takes vector observations (MLP actor and critic); {cfg.env.id} gives pixels. Use algo=ppo")
        sec = self.section
        obs_dim = math.prod(obs_space.shape)
        self.act_dim = A = math.prod(action_space.shape)
        low = torch.as_tensor(action_space.low, dtype=torch.float32).reshape(A)
        high = torch.as_tensor(action_space.high, dtype=torch.float32).reshape(A)
        self.low, self.high = low, high
        self.low_np, self.high_np = low.numpy(), high.numpy()
        self.scale, self.bias = scale, bias = (high - low) / 2.0, (high + low) / 2.0

        self.actor = Actor(obs_dim, A, sec.hidden, scale, bias).to(self.device)
        self.critic = Critic(obs_dim, A, sec.hidden, scale, bias).to(self.device)
        self.actor_target = copy.deepcopy(self.actor)
        self.critic_target = copy.deepcopy(self.critic)
        for p in (*self.actor_target.parameters(), *self.critic_target.parameters()):
            p.requires_grad_(False)
        # Parameter lists made once: the soft update and the actor's backward take them as they are.
        self._actor_params = list(self.actor.parameters())
        self._critic_params = list(self.critic.parameters())
        self._online = [*self._actor_params, *self._critic_params]
        self._targets = [*self.actor_target.parameters(), *self.critic_target.parameters()]
        make_opt = adam if sec.optimizer == "adam" else rmsprop
        self.actor_optimizer = make_opt(self._actor_params, lr=sec.actor_lr)
        self.critic_optimizer = make_opt(self._critic_params, lr=sec.critic_lr)

        obs_dtype = torch.from_numpy(np.zeros(0, obs_space.dtype)).dtype
        self.replay = ReplayBuffer(sec.buffer_size, tuple(obs_space.shape), obs_dtype,
                                   action_shape=(A,), action_dtype=torch.float32)
        self.rng = np.random.default_rng(cfg.seed)
        self.noise = make_noise(sec.noise, cfg.env.num_envs, A, sec.noise_sigma, sec.noise_theta,
                                sec.noise_dt, seed=np.random.SeedSequence([cfg.seed, 2]))
        self._noise_sq = 0.0  # sum of squared noise (unit scale) since the last learn, for the metric
        self._noise_n = 0
        self.env_steps = 0
        self.grad_steps = 0

    # ------------------------------------------------------------------------- acting
    @torch.no_grad()
    def act(self, obs: torch.Tensor, starts: torch.Tensor, state: State) -> tuple[torch.Tensor, Extras, State]:
        n = len(obs)
        if self.env_steps < self.section.learning_starts:
            action = torch.from_numpy(self.rng.uniform(self.low_np, self.high_np, size=(n, self.act_dim)).astype(np.float32))
        else:
            unit = self.actor.unit(obs.to(self.device)).cpu()
            if self.noise is not None:
                if starts.any():
                    self.noise.reset(starts.numpy() > 0)
                eps = self.noise.sample()
                self._noise_sq += float(np.dot(eps.ravel(), eps.ravel()))
                self._noise_n += eps.size
                unit = (unit + torch.from_numpy(eps)).clamp_(-1.0, 1.0)
            action = torch.addcmul(self.bias, unit, self.scale)
            action = torch.clamp(action, self.low, self.high)
        self.env_steps += n
        return action, {}, None

    @torch.no_grad()
    def predict(self, obs: torch.Tensor, starts: torch.Tensor, state: State,
                deterministic: bool = False) -> tuple[torch.Tensor, State]:
        """The actor's action, without noise (DDPG's policy is deterministic either way)."""
        self.check_obs(obs)
        return self.actor(obs.to(self.device)).cpu(), None

    def env_action(self, action: torch.Tensor) -> np.ndarray:
        a = action.numpy().astype(np.float32, copy=False).reshape(len(action), self.act_dim)
        return np.clip(a, self.low_np, self.high_np).reshape(len(action), *self.action_space.shape)

    # ------------------------------------------------------------------------- learning
    def learn(self, buf: RolloutBuffer, last_obs: torch.Tensor, last_starts: torch.Tensor,
              state: State, state0: State, progress: float) -> dict[str, float]:
        sec, ic = self.section, self.cfg.intrinsic
        self.replay.add_rollout(buf)
        metrics: dict[str, float] = {}
        if self._noise_n:
            metrics["ddpg/noise_scale"] = math.sqrt(self._noise_sq / self._noise_n)
            self._noise_sq, self._noise_n = 0.0, 0
        if self.env_steps < sec.learning_starts:
            return metrics
        steps = sec.gradient_steps or buf.num_steps * buf.num_envs
        gamma, tau = sec.gamma, sec.tau
        ext_coef, int_coef = ic.ext_coef, ic.int_coef
        critic_sum = torch.zeros((), device=self.device)
        actor_sum = torch.zeros((), device=self.device)
        q_sum = torch.zeros((), device=self.device)
        for _ in range(steps):
            b = self.replay.sample(sec.batch_size, self.rng)
            if self.device.type != "cpu":
                b = {k: v.to(self.device) for k, v in b.items()}
            reward = ext_coef * b["rewards"]
            if self.use_intrinsic:
                reward = reward + int_coef * b["int_rewards"]

            # 1. The critic regresses on the targets' one-step bootstrap.
            with torch.no_grad():
                next_q = self.critic_target(b["next_obs"], self.actor_target(b["next_obs"]))
                target = reward + gamma * (1.0 - b["terminated"]) * next_q
            q = self.critic(b["obs"], b["actions"])
            critic_loss = nn.functional.mse_loss(q, target)
            self.critic_optimizer.zero_grad(set_to_none=True)
            critic_loss.backward()
            if sec.max_grad_norm is not None:
                nn.utils.clip_grad_norm_(self._critic_params, sec.max_grad_norm)
            self.critic_optimizer.step()

            # 2. The actor climbs Q(s, pi(s)); the backward stops at the actor's weights, so the
            # critic's gradients (which nothing would use) are never computed.
            actor_loss = -self.critic(b["obs"], self.actor(b["obs"])).mean()
            self.actor_optimizer.zero_grad(set_to_none=True)
            actor_loss.backward(inputs=self._actor_params)
            if sec.max_grad_norm is not None:
                nn.utils.clip_grad_norm_(self._actor_params, sec.max_grad_norm)
            self.actor_optimizer.step()

            # 3. Both targets follow.
            with torch.no_grad():
                soft_update(self._targets, self._online, tau)
                critic_sum += critic_loss
                actor_sum += actor_loss
                q_sum += q.mean()
        self.grad_steps += steps
        metrics["loss/critic"] = float(critic_sum) / steps
        metrics["loss/actor"] = float(actor_sum) / steps
        metrics["ddpg/q_mean"] = float(q_sum) / steps
        return metrics

    # ------------------------------------------------------------------------- the rest
    def parameters(self) -> Iterable[torch.Tensor]:
        return self._online

    @property
    def policy(self) -> nn.Module:
        return self.actor

    def state_dict(self) -> dict[str, Any]:
        return {"actor": self.actor.state_dict(), "critic": self.critic.state_dict(),
                "actor_target": self.actor_target.state_dict(), "critic_target": self.critic_target.state_dict(),
                "actor_optimizer": self.actor_optimizer.state_dict(),
                "critic_optimizer": self.critic_optimizer.state_dict(),
                "replay": self.replay.state_dict(),
                "noise": self.noise.state_dict() if self.noise is not None else None,
                "rng": self.rng.bit_generator.state, "env_steps": self.env_steps, "grad_steps": self.grad_steps}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.actor.load_state_dict(state["actor"])
        self.critic.load_state_dict(state["critic"])
        self.actor_target.load_state_dict(state["actor_target"])
        self.critic_target.load_state_dict(state["critic_target"])
        self.actor_optimizer.load_state_dict(state["actor_optimizer"])
        self.critic_optimizer.load_state_dict(state["critic_optimizer"])
        self.replay.load_state_dict(state["replay"])
        if self.noise is not None and state["noise"] is not None:
            self.noise.load_state_dict(state["noise"])
        self.rng.bit_generator.state = state["rng"]
        self.env_steps, self.grad_steps = state["env_steps"], state["grad_steps"]
