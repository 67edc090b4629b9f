"""Actor-critic with an optional LSTM core, a head chosen from the action space, and two
value heads (extrinsic and intrinsic)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch
from torch import nn

from explab.config import ModelConfig
from explab.nets import LSTMCore, build_encoder, layer_init
from explab.nets.heads import build_head

State = tuple[torch.Tensor, torch.Tensor] | None


class ActorCritic(nn.Module):
    """One network for every intrinsic method: the intrinsic value head is always built, so
    checkpoints keep one shape, and it is trained only when a bonus is used."""

    def __init__(self, obs_space: gym.spaces.Box, action_space: gym.Space, cfg: ModelConfig, pixels: bool) -> None:
        super().__init__()
        self.encoder = build_encoder(cfg.encoder, tuple(obs_space.shape), cfg.hidden, pixels)
        feat = self.encoder.out_dim
        self.core: LSTMCore | None = None
        if cfg.core == "lstm":
            self.core = LSTMCore(feat, cfg.lstm_hidden)
            feat = cfg.lstm_hidden
        self.actor = build_head(feat, action_space, cfg.log_std_init)
        self.critic_ext = layer_init(nn.Linear(feat, 1), gain=1.0)
        self.critic_int = layer_init(nn.Linear(feat, 1), gain=1.0)

    @property
    def recurrent(self) -> bool:
        return self.core is not None

    def initial_state(self, batch: int) -> State:
        return self.core.initial_state(batch) if self.core is not None else None

    def _features(self, obs: torch.Tensor, starts: torch.Tensor, state: State) -> tuple[torch.Tensor, State]:
        """``obs`` is [T, B, ...]; returns features [T, B, F]."""
        T, B = obs.shape[:2]
        feat = self.encoder(obs.reshape(T * B, *obs.shape[2:]))
        if self.core is None:
            return feat.view(T, B, -1), None
        return self.core(feat.view(T, B, -1), starts, state)

    def act(
        self, obs: torch.Tensor, starts: torch.Tensor, state: State, deterministic: bool = False
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, State]:
        """One step for N envs: action, log-prob, V_ext, V_int, next state."""
        feat, state = self._features(obs.unsqueeze(0), starts.unsqueeze(0), state)
        feat = feat[0]
        action, logp = self.actor.sample(feat, deterministic)
        return action, logp, self.critic_ext(feat).squeeze(-1), self.critic_int(feat).squeeze(-1), state

    def values(self, obs: torch.Tensor, starts: torch.Tensor, state: State) -> tuple[torch.Tensor, torch.Tensor]:
        feat, _ = self._features(obs.unsqueeze(0), starts.unsqueeze(0), state)
        return self.critic_ext(feat[0]).squeeze(-1), self.critic_int(feat[0]).squeeze(-1)

    def evaluate(
        self, obs: torch.Tensor, actions: torch.Tensor, starts: torch.Tensor, state: State
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """For [T, B] sequences (T = 1 for a shuffled feed-forward minibatch): log-prob,
        entropy, V_ext, V_int, each [T, B]."""
        feat, _ = self._features(obs, starts, state)
        logp, ent = self.actor.log_prob_entropy(feat, actions)
        return logp, ent, self.critic_ext(feat).squeeze(-1), self.critic_int(feat).squeeze(-1)

    def env_action(self, action: torch.Tensor) -> np.ndarray:
        return self.actor.env_action(action)
