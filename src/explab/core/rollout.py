"""Preallocated rollout storage shared by every on-policy learner and intrinsic method."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch


@dataclass
class Transitions:
    """What an intrinsic-reward method sees: ``[T, N, ...]`` tensors of one rollout.

    ``next_obs[t]`` is the true successor of ``obs[t]``: at an episode end it is the final
    observation, not the first one of the next episode. ``episode_starts[t]`` is 1 where
    ``obs[t]`` opens an episode. ``env_state`` holds per-environment state a method keeps
    across rollouts (a recurrent belief, an episodic memory), keyed by the method.
    """

    obs: torch.Tensor
    actions: torch.Tensor
    next_obs: torch.Tensor
    episode_starts: torch.Tensor
    dones: torch.Tensor
    env_state: dict[str, Any] | None = None


class RolloutBuffer:
    """``[T, N]`` tensors for one rollout, allocated once; observations keep their dtype
    (uint8 pixels stay uint8)."""

    def __init__(
        self,
        num_steps: int,
        num_envs: int,
        obs_shape: tuple[int, ...],
        obs_dtype: torch.dtype,
        device: torch.device | str = "cpu",
    ) -> None:
        T, N = num_steps, num_envs
        self.num_steps, self.num_envs = T, N
        kw: dict[str, Any] = {"device": device}
        # obs[T] is the observation after the last step, the start of the next rollout.
        self.obs = torch.zeros((T + 1, N, *obs_shape), dtype=obs_dtype, **kw)
        self.actions = torch.zeros((T, N), dtype=torch.long, **kw)
        self.logprobs = torch.zeros((T, N), **kw)
        self.rewards = torch.zeros((T, N), **kw)
        self.int_rewards = torch.zeros((T, N), **kw)
        self.terminated = torch.zeros((T, N), **kw)
        self.truncated = torch.zeros((T, N), **kw)
        self.episode_starts = torch.zeros((T + 1, N), **kw)
        self.values_ext = torch.zeros((T, N), **kw)
        self.values_int = torch.zeros((T, N), **kw)
        self.final_values_ext = torch.zeros((T, N), **kw)
        # Final observations of episodes that ended inside the rollout: (t, env) -> obs.
        self.final_obs: dict[tuple[int, int], torch.Tensor] = {}
        self.advantages = torch.zeros((T, N), **kw)
        self.returns_ext = torch.zeros((T, N), **kw)
        self.returns_int = torch.zeros((T, N), **kw)

    def start(self, obs: torch.Tensor, episode_starts: torch.Tensor) -> None:
        """Begin a rollout from the last one's final observation."""
        self.obs[0] = obs
        self.episode_starts[0] = episode_starts
        self.final_obs.clear()

    @property
    def dones(self) -> torch.Tensor:
        return torch.clamp(self.terminated + self.truncated, max=1.0)

    def next_obs(self) -> torch.Tensor:
        """Successor observations with episode ends patched to their true final observation."""
        nxt = self.obs[1:].clone()
        for (t, i), final in self.final_obs.items():
            nxt[t, i] = final
        return nxt

    def transitions(self, env_state: dict[str, Any] | None = None) -> Transitions:
        return Transitions(
            obs=self.obs[:-1],
            actions=self.actions,
            next_obs=self.next_obs(),
            episode_starts=self.episode_starts[:-1],
            dones=self.dones,
            env_state=env_state,
        )
