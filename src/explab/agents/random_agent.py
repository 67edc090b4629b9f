"""Uniform random actions, trained on nothing, evaluated like every other learner: the floor
a method must beat (the thesis's Random baseline)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import torch

from explab.agents.base import Extras, Learner
from explab.agents.policy import State
from explab.core.rollout import RolloutBuffer
from explab.nets.heads import random_actions
from explab.registry import LEARNERS


@LEARNERS.register()
class RandomAgent(Learner):
    name = "random"
    description = "uniform random actions from the action space (a baseline)"

    def __init__(self, obs_space: gym.Space, action_space: gym.Space, cfg: Any, pixels: bool,
                 use_intrinsic: bool, int_episodic: bool = False) -> None:
        super().__init__(obs_space, action_space, cfg, pixels, use_intrinsic, int_episodic)
        self.rng = np.random.default_rng(cfg.seed)

    @property
    def num_steps(self) -> int:
        return 128

    def _draw(self, n: int) -> torch.Tensor:
        return torch.as_tensor(random_actions(self.action_space, self.rng, n))

    def act(self, obs: torch.Tensor, starts: torch.Tensor, state: State) -> tuple[torch.Tensor, Extras, State]:
        return self._draw(len(obs)), {}, None

    def predict(self, obs: torch.Tensor, starts: torch.Tensor, state: State,
                deterministic: bool = False) -> tuple[torch.Tensor, State]:
        # From torch's RNG, which the evaluator forks: evaluation leaves training's draws alone.
        rng = np.random.default_rng(int(torch.randint(0, 2**31 - 1, ())))
        return torch.as_tensor(random_actions(self.action_space, rng, len(obs))), None

    def env_action(self, action: torch.Tensor) -> np.ndarray:
        return action.numpy()

    def learn(self, buf: RolloutBuffer, last_obs: torch.Tensor, last_starts: torch.Tensor,
              state: State, state0: State, progress: float) -> dict[str, float]:
        return {}

    warm_keys = ()  # no weights

    def state_dict(self) -> dict[str, Any]:
        return {"rng": self.rng.bit_generator.state}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.rng.bit_generator.state = state["rng"]
