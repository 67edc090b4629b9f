"""Preallocated rollout storage shared by every on-policy learner and intrinsic method."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import torch


@dataclass
class Transitions:
    """What an intrinsic-reward method sees: ``[T, N, ...]`` tensors of one rollout.

    The successor of ``obs[t]`` is the next stored observation, except at an episode end,
    where it is the episode's final observation (``finals[(t, env)]``), not the first one of
    the next episode. :meth:`gather_next` reads successors by flat index ``t * N + env``
    without materialising a second copy of the rollout's observations, which for pixels would
    double the rollout's memory; :attr:`next_obs` builds the whole ``[T, N, ...]`` tensor for
    methods that want it. ``episode_starts[t]`` is 1 where ``obs[t]`` opens an episode.
    ``actions`` are in the env's own space: ``[T, N]`` indices for Discrete, ``[T, N, A]``
    floats for Box (the policy's unclipped sample). A method that keeps per-environment state
    across rollouts (a recurrent belief, an episodic memory) holds it itself, resets an env's
    part where ``episode_starts`` says, and saves it in its ``state_dict``.
    """

    obs: torch.Tensor
    actions: torch.Tensor | None
    episode_starts: torch.Tensor | None
    dones: torch.Tensor | None
    successors: torch.Tensor | None = None
    finals: dict[tuple[int, int], torch.Tensor] = field(default_factory=dict)
    next_obs_given: torch.Tensor | None = None

    @classmethod
    def from_next_obs(cls, obs: torch.Tensor, next_obs: torch.Tensor, **kw: Any) -> Transitions:
        """Build from an explicit ``[T, N, ...]`` successor tensor (tests, offline data)."""
        kw.setdefault("actions", None)
        kw.setdefault("episode_starts", None)
        kw.setdefault("dones", None)
        return cls(obs=obs, next_obs_given=next_obs, **kw)

    @property
    def num_steps(self) -> int:
        return self.obs.shape[0]

    @property
    def num_envs(self) -> int:
        return self.obs.shape[1]

    def __len__(self) -> int:
        return self.num_steps * self.num_envs

    def gather_next(self, flat_idx: torch.Tensor) -> torch.Tensor:
        """Successor observations at flat indices ``t * N + env``."""
        shape = self.obs.shape[2:]
        if self.next_obs_given is not None:
            return self.next_obs_given.reshape(-1, *shape)[flat_idx]
        out = self.successors.reshape(-1, *shape)[flat_idx]
        if self.finals:
            keys = torch.tensor([t * self.num_envs + i for t, i in self.finals])
            hit_row, hit_key = torch.nonzero(flat_idx.unsqueeze(1) == keys.unsqueeze(0), as_tuple=True)
            if len(hit_row):
                finals = list(self.finals.values())
                out[hit_row] = torch.stack([finals[k] for k in hit_key.tolist()])
        return out

    @property
    def next_obs(self) -> torch.Tensor:
        if self.next_obs_given is not None:
            return self.next_obs_given
        return self.gather_next(torch.arange(len(self))).view(self.obs.shape)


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
        action_shape: tuple[int, ...] = (),
        action_dtype: torch.dtype = torch.long,
    ) -> None:
        T, N = num_steps, num_envs
        self.num_steps, self.num_envs = T, N
        kw: dict[str, Any] = {"device": device}
        # obs[T] is the observation after the last step, the start of the next rollout.
        self.obs = torch.zeros((T + 1, N, *obs_shape), dtype=obs_dtype, **kw)
        self.actions = torch.zeros((T, N, *action_shape), dtype=action_dtype, **kw)
        self.logprobs = torch.zeros((T, N), **kw)
        self.rewards = torch.zeros((T, N), **kw)
        self.int_rewards = torch.zeros((T, N), **kw)
        # 0 where the intrinsic method gave no valid bonus (e.g. SGEM's first steps).
        self.int_valid = torch.ones((T, N), **kw)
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
        return self.transitions().next_obs

    def transitions(self) -> Transitions:
        return Transitions(
            obs=self.obs[:-1],
            actions=self.actions,
            episode_starts=self.episode_starts[:-1],
            dones=self.dones,
            successors=self.obs[1:],
            finals=dict(self.final_obs),
        )

    _TENSORS = ("obs", "actions", "logprobs", "rewards", "int_rewards", "int_valid", "terminated",
                "truncated", "episode_starts", "values_ext", "values_int", "final_values_ext",
                "advantages", "returns_ext", "returns_int")

    def to(self, device: torch.device | str) -> RolloutBuffer:
        """This rollout on ``device``, moved once per update (itself where it already is)."""
        if torch.device(device) == self.obs.device:
            return self
        out = object.__new__(RolloutBuffer)
        out.__dict__.update(self.__dict__)
        for name in self._TENSORS:
            setattr(out, name, getattr(self, name).to(device))
        out.final_obs = {k: v.to(device) for k, v in self.final_obs.items()}
        return out
