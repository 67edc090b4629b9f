"""Synchronous n-step advantage actor-critic: the counterpart of A3C (Mnih et al. 2016) with
the asynchronous workers replaced by parallel environments, feed-forward or LSTM."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import gymnasium as gym
import torch
from torch import nn

from explab.agents.base import ActorCriticLearner
from explab.agents.policy import State
from explab.config.checks import check_positive, check_range, check_unit
from explab.core.optim import adam
from explab.core.rollout import RolloutBuffer
from explab.core.spike_guard import SpikeGuard
from explab.registry import LEARNERS


@dataclass
class A2CConfig:
    # Pathak et al.'s A3C settings for the ICM experiments: 20-step rollouts, entropy 0.01,
    # gradient norm clipped at 40. gae_lambda 1 makes the advantages n-step returns.
    num_steps: int = 20
    # The optimiser's learning rate; 0 trains nothing.
    lr: float = 7e-4
    # RMSprop (alpha 0.99), as A3C, or Adam.
    optimizer: Literal["rmsprop", "adam"] = "rmsprop"
    # The optimiser's epsilon, added to each coordinate's RMS gradient. 1e-5 is OpenAI
    # baselines' and SB3's, tuned on Atari's clipped, frequent rewards; on a rare reward most
    # of an LSTM's coordinates have an RMS gradient far below it, and then move at a small
    # fraction of the learning rate (docs/performance.md). TF's Adam, Pathak's A3C: 1e-8.
    eps: float = 1e-5
    # Decay the learning rate linearly to 0 over total_steps.
    anneal_lr: bool = False
    # Discount of the extrinsic return.
    gamma: float = 0.99
    # GAE's lambda; 1: n-step returns over the rollout.
    gae_lambda: float = 1.0
    # Weight of the entropy bonus.
    ent_coef: float = 0.01
    # Weight of the value losses.
    vf_coef: float = 0.5
    # The gradient's norm is clipped to this.
    max_grad_norm: float = 40.0
    # Normalise the rollout's advantages to mean 0, std 1.
    norm_adv: bool = False
    # Skip an update whose gradient norm is over this many times the median of the last 100
    # updates' (a2c/skipped says which): one such update can collapse the policy under
    # RMSprop (docs/performance.md). None: every update is taken.
    skip_spikes: float | None = None

    def check(self, cfg: Any) -> None:
        check_positive({"a2c.num_steps": self.num_steps, "a2c.max_grad_norm": self.max_grad_norm})
        check_range({"a2c.skip_spikes": self.skip_spikes}, 1.0, low_open=True,
                    hint="a ratio to the median gradient norm, above 1; null never skips")
        check_range({"a2c.lr": self.lr}, 0, hint="0 trains nothing")
        check_range({"a2c.eps": self.eps}, 0, low_open=True, hint="a small positive number, e.g. 1e-5 or 1e-8")
        check_range({"a2c.ent_coef": self.ent_coef, "a2c.vf_coef": self.vf_coef}, 0)
        check_unit({"a2c.gamma": self.gamma, "a2c.gae_lambda": self.gae_lambda})


@LEARNERS.register()
class A2C(ActorCriticLearner):
    """One gradient step per rollout on the whole ``[T, N]`` batch (whole sequences for an
    LSTM, from the state the rollout began with)."""

    name = "a2c"
    config_class = A2CConfig
    description = "synchronous n-step advantage actor-critic (A3C's counterpart), feed-forward or LSTM"

    def __init__(self, obs_space: gym.Space, action_space: gym.Space, cfg: Any, pixels: bool,
                 use_intrinsic: bool, int_episodic: bool = False) -> None:
        super().__init__(obs_space, action_space, cfg, pixels, use_intrinsic, int_episodic)
        sec = self.section
        if sec.optimizer == "rmsprop":
            self.optimizer = torch.optim.RMSprop(self.policy.trainable_parameters(), lr=sec.lr, alpha=0.99, eps=sec.eps)
        else:
            self.optimizer = adam(self.policy.trainable_parameters(), lr=sec.lr, eps=sec.eps)
        self.spike_guard = SpikeGuard(sec.skip_spikes) if sec.skip_spikes is not None else None

    def update(self, buf: RolloutBuffer, state0: State) -> dict[str, float]:
        cfg = self.section
        obs, starts = buf.obs[:-1], buf.episode_starts[:-1]
        with self.amp():  # bf16 autocast for the network's passes (precision=)
            logp, ent, v_ext, v_int = self.policy.evaluate(obs, buf.actions, starts, state0)
        adv = buf.advantages
        if cfg.norm_adv:
            adv = (adv - adv.mean()) / (adv.std() + 1e-8)
        pg_loss = -(adv.detach() * logp).mean()
        v_loss_ext = self.value_loss(v_ext, buf.values_ext, buf.returns_ext, None)
        loss = pg_loss - cfg.ent_coef * ent.mean() + cfg.vf_coef * v_loss_ext
        v_loss_int = torch.zeros((), device=self.device)
        if self.use_intrinsic:
            v_loss_int = self.value_loss(v_int, buf.values_int, buf.returns_int, None)
            loss = loss + cfg.vf_coef * v_loss_int
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        grad_norm = nn.utils.clip_grad_norm_(self.policy.trainable_parameters(), cfg.max_grad_norm)
        out = {"loss/pg": float(pg_loss.detach()), "loss/v_ext": float(v_loss_ext.detach()), "loss/v_int": float(v_loss_int.detach()),
               "loss/ent": float(ent.mean().detach()), "a2c/grad_norm": float(grad_norm)}
        skip = self.spike_guard is not None and self.spike_guard.skip(float(grad_norm))
        if not skip:
            self.optimizer.step()
        if self.spike_guard is not None:
            out["a2c/skipped"] = float(skip)
        return out

    def state_dict(self) -> dict[str, Any]:
        state = {"policy": self.policy.state_dict(), "optimizer": self.optimizer.state_dict()}
        if self.spike_guard is not None:
            state["spike_guard"] = self.spike_guard.state_dict()
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.policy.load_state_dict(state["policy"])
        self.optimizer.load_state_dict(state["optimizer"])
        if self.spike_guard is not None and "spike_guard" in state:
            self.spike_guard.load_state_dict(state["spike_guard"])
