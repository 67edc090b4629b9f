"""DQN (Mnih et al. 2015) with a replay buffer, a target network, an epsilon-greedy schedule
and the Huber loss; double DQN (van Hasselt et al. 2016) as an option. It learns from
``ext_coef * r_E + int_coef * r_I``, the intrinsic reward stored with each transition."""

from __future__ import annotations

import copy
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from torch import nn

from explab.agents.base import Extras, Learner
from explab.agents.policy import State
from explab.config.checks import check_positive, check_range, check_unit
from explab.core.optim import adam
from explab.core.replay import ReplayBuffer
from explab.core.rollout import RolloutBuffer
from explab.errors import ConfigError
from explab.nets import build_encoder, layer_init
from explab.registry import LEARNERS


@dataclass
class DQNConfig:
    # Steps per environment collected between training phases (SB3's train_freq).
    num_steps: int = 4
    # Gradient steps after each collected segment.
    gradient_steps: int = 1
    # Adam's learning rate; 0 trains nothing.
    lr: float = 1e-4
    # Discount of the return the Q-values estimate.
    gamma: float = 0.99
    # Transitions the replay buffer holds (saved in every checkpoint).
    buffer_size: int = 100_000
    # Transitions per gradient step.
    batch_size: int = 64
    # Transitions collected (all envs counted) before the first gradient step.
    learning_starts: int = 1_000
    # Copy the online network into the target one every this many env steps.
    target_update_every: int = 1_000
    # Epsilon of the epsilon-greedy policy at the start.
    eps_start: float = 1.0
    # The floor epsilon decays to.
    eps_end: float = 0.05
    # Fraction of total_steps over which epsilon falls linearly from eps_start to eps_end.
    eps_fraction: float = 0.1
    # Set: epsilon decays geometrically instead, max(eps_end, eps_start * eps_decay**k) after
    # k environment steps, and eps_fraction is ignored (the RND thesis's DQN: 1.0, x0.999, down to
    # 0.01). k counts transitions: every env of the vector counts, so one step of 8 envs
    # multiplies epsilon by eps_decay**8.
    eps_decay: float | None = None
    # Double DQN: the online network picks the next action, the target network values it.
    double: bool = True
    # The gradient's norm is clipped to this.
    max_grad_norm: float = 10.0

    def check(self, cfg: Any) -> None:
        check_positive({"dqn.num_steps": self.num_steps, "dqn.gradient_steps": self.gradient_steps,
                        "dqn.batch_size": self.batch_size, "dqn.buffer_size": self.buffer_size,
                        "dqn.target_update_every": self.target_update_every,
                        "dqn.max_grad_norm": self.max_grad_norm})
        check_range({"dqn.lr": self.lr}, 0, hint="0 trains nothing")
        check_range({"dqn.learning_starts": self.learning_starts}, 0)
        check_unit({"dqn.gamma": self.gamma, "dqn.eps_start": self.eps_start, "dqn.eps_end": self.eps_end})
        check_range({"dqn.eps_fraction": self.eps_fraction}, 0, 1, low_open=True,
                    hint="the fraction of total_steps epsilon falls over")
        check_range({"dqn.eps_decay": self.eps_decay}, 0, 1, low_open=True, high_open=True,
                    hint="a factor per env step, e.g. 0.999; dqn.eps_decay=none for the linear "
                         "schedule of dqn.eps_fraction")
        if self.buffer_size < cfg.env.num_envs * self.num_steps:
            raise ConfigError(
                f"config key 'dqn.buffer_size' ({self.buffer_size}) must hold at least one "
                f"collected segment, env.num_envs * dqn.num_steps = {cfg.env.num_envs * self.num_steps}"
            )
        if cfg.model.core != "ff":
            raise ConfigError("config key 'model.core': dqn takes a feed-forward network (model.core=ff)")


class QNetwork(nn.Module):
    def __init__(self, obs_space: gym.Space, n: int, model: Any, pixels: bool) -> None:
        super().__init__()
        self.encoder = build_encoder(model.encoder, tuple(obs_space.shape), model.hidden, pixels)
        self.q = layer_init(nn.Linear(self.encoder.out_dim, n), gain=1.0)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.q(self.encoder(obs))


@LEARNERS.register()
class DQN(Learner):
    name = "dqn"
    config_class = DQNConfig
    description = "DQN with replay, target network, epsilon-greedy and Huber loss; dqn.double for double DQN"
    warm_keys = ("q", "target")

    def __init__(self, obs_space: gym.Space, action_space: gym.Space, cfg: Any, pixels: bool,
                 use_intrinsic: bool, int_episodic: bool = False) -> None:
        super().__init__(obs_space, action_space, cfg, pixels, use_intrinsic, int_episodic)
        if not isinstance(action_space, gym.spaces.Discrete):
            raise ConfigError(f"algo=dqn needs Discrete actions; {cfg.env.id} has {action_space}. Use algo=ppo")
        sec = self.section
        self.n = int(action_space.n)
        self.q = QNetwork(obs_space, self.n, cfg.model, pixels).to(self.device)
        self.target = copy.deepcopy(self.q)
        for p in self.target.parameters():
            p.requires_grad_(False)
        self.optimizer = adam(self.q.parameters(), lr=sec.lr)
        obs_dtype = torch.from_numpy(np.zeros(0, obs_space.dtype)).dtype
        self.replay = ReplayBuffer(sec.buffer_size, tuple(obs_space.shape), obs_dtype)
        self.rng = np.random.default_rng(cfg.seed)
        self.env_steps = 0
        self.updates = 0

    @property
    def epsilon(self) -> float:
        sec = self.section
        if sec.eps_decay is not None:
            return max(sec.eps_end, sec.eps_start * sec.eps_decay ** self.env_steps)
        frac = min(1.0, self.env_steps / max(1.0, sec.eps_fraction * self.cfg.total_steps))
        return sec.eps_start + frac * (sec.eps_end - sec.eps_start)

    def _greedy(self, obs: torch.Tensor) -> torch.Tensor:
        return self.q(obs.to(self.device)).argmax(-1).cpu()

    def act(self, obs: torch.Tensor, starts: torch.Tensor, state: State) -> tuple[torch.Tensor, Extras, State]:
        n = len(obs)
        explore = self.rng.random(n) < self.epsilon
        random = torch.from_numpy(self.rng.integers(self.n, size=n))
        action = torch.where(torch.from_numpy(explore), random, self._greedy(obs))
        self.env_steps += n
        return action, {}, None

    def predict(self, obs: torch.Tensor, starts: torch.Tensor, state: State,
                deterministic: bool = False) -> tuple[torch.Tensor, State]:
        self.check_obs(obs)
        return self._greedy(obs), None

    def env_action(self, action: torch.Tensor) -> np.ndarray:
        return action.numpy() + int(self.action_space.start)

    def learn(self, buf: RolloutBuffer, last_obs: torch.Tensor, last_starts: torch.Tensor,
              state: State, state0: State, progress: float) -> dict[str, float]:
        sec, ic = self.section, self.cfg.intrinsic
        self.replay.add_rollout(buf)
        metrics: dict[str, float] = {"dqn/epsilon": self.epsilon}
        if len(self.replay) < sec.learning_starts:
            return metrics
        losses, qs = [], []
        for _ in range(sec.gradient_steps):
            b = {k: v.to(self.device) for k, v in self.replay.sample(sec.batch_size, self.rng).items()}
            reward = ic.ext_coef * b["rewards"]
            if self.use_intrinsic:
                reward = reward + ic.int_coef * b["int_rewards"]
            with torch.no_grad():
                next_q = self.target(b["next_obs"])
                if sec.double:
                    best = self.q(b["next_obs"]).argmax(-1, keepdim=True)
                    next_v = next_q.gather(-1, best).squeeze(-1)
                else:
                    next_v = next_q.max(-1).values
                target = reward + sec.gamma * (1.0 - b["terminated"]) * next_v
            q = self.q(b["obs"]).gather(-1, b["actions"].unsqueeze(-1)).squeeze(-1)
            loss = nn.functional.smooth_l1_loss(q, target)
            self.optimizer.zero_grad(set_to_none=True)
            loss.backward()
            nn.utils.clip_grad_norm_(self.q.parameters(), sec.max_grad_norm)
            self.optimizer.step()
            losses.append(loss.detach())
            qs.append(q.detach().mean())
        before = self.updates
        self.updates = self.env_steps // sec.target_update_every
        if self.updates != before:
            self.target.load_state_dict(self.q.state_dict())
        metrics["loss/q"] = float(torch.stack(losses).mean())
        metrics["dqn/q_mean"] = float(torch.stack(qs).mean())
        return metrics

    def parameters(self) -> Iterable[torch.Tensor]:
        return self.q.parameters()

    @property
    def policy(self) -> nn.Module:
        return self.q

    def state_dict(self) -> dict[str, Any]:
        return {"q": self.q.state_dict(), "target": self.target.state_dict(),
                "optimizer": self.optimizer.state_dict(), "replay": self.replay.state_dict(),
                "rng": self.rng.bit_generator.state, "env_steps": self.env_steps, "updates": self.updates}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.q.load_state_dict(state["q"])
        self.target.load_state_dict(state["target"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.replay.load_state_dict(state["replay"])
        self.rng.bit_generator.state = state["rng"]
        self.env_steps, self.updates = state["env_steps"], state["updates"]
