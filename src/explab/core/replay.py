"""A circular replay buffer for off-policy learners, filled from collected rollout segments.

Each transition keeps its extrinsic and its intrinsic reward apart, so the learner mixes them
(``ext_coef * r_E + int_coef * r_I``) when it samples, and its true successor observation
(the final one at an episode end): a truncated episode bootstraps, a terminated one does not.
Actions are stored as the rollout holds them: ``action_shape=()``, ``torch.long`` indices for
Discrete (DQN, the default), ``action_shape=(A,)``, ``torch.float32`` vectors for Box (DDPG).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from explab.core.rollout import RolloutBuffer


class ReplayBuffer:
    _FIELDS = ("obs", "next_obs", "actions", "rewards", "int_rewards", "terminated")

    def __init__(self, capacity: int, obs_shape: tuple[int, ...], obs_dtype: torch.dtype,
                 action_shape: tuple[int, ...] = (), action_dtype: torch.dtype = torch.long) -> None:
        self.capacity = capacity
        self.obs = torch.zeros((capacity, *obs_shape), dtype=obs_dtype)
        self.next_obs = torch.zeros_like(self.obs)
        self.actions = torch.zeros((capacity, *action_shape), dtype=action_dtype)
        self.rewards = torch.zeros(capacity)
        self.int_rewards = torch.zeros(capacity)
        self.terminated = torch.zeros(capacity)
        self.pos = 0
        self.size = 0

    def __len__(self) -> int:
        return self.size

    def add_rollout(self, buf: RolloutBuffer) -> None:
        """Every transition of a filled segment (no larger than the buffer), time-major."""
        tr = buf.transitions()
        n = len(tr)
        items = {
            "obs": tr.obs.reshape(n, *tr.obs.shape[2:]),
            "next_obs": tr.next_obs.reshape(n, *tr.obs.shape[2:]),
            "actions": buf.actions.reshape(n, *buf.actions.shape[2:]),
            "rewards": buf.rewards.reshape(n),
            "int_rewards": buf.int_rewards.reshape(n),
            "terminated": buf.terminated.reshape(n),
        }
        if self.pos + n <= self.capacity:  # the usual case: one contiguous copy per field
            rows: slice | torch.Tensor = slice(self.pos, self.pos + n)
        else:
            rows = (self.pos + torch.arange(n)) % self.capacity
        for name, value in items.items():
            getattr(self, name)[rows] = value
        self.pos = int((self.pos + n) % self.capacity)
        self.size = min(self.capacity, self.size + n)

    def sample(self, batch_size: int, rng: np.random.Generator) -> dict[str, torch.Tensor]:
        idx = torch.from_numpy(rng.integers(self.size, size=batch_size))
        return {name: getattr(self, name)[idx] for name in self._FIELDS}

    def state_dict(self) -> dict[str, Any]:
        return {"pos": self.pos, "size": self.size,
                **{name: getattr(self, name)[: self.size].clone() for name in self._FIELDS}}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.pos, self.size = state["pos"], state["size"]
        for name in self._FIELDS:
            getattr(self, name)[: self.size] = state[name]
