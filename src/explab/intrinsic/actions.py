"""How a bonus model reads the env's actions, shared by the methods that model dynamics
(ICM, SGEM): Discrete actions as indices from 0 (one-hot where a network takes them in), Box
actions as flat vectors clipped to the bounds (the policy's Gaussian sample is unclipped, but
the env only ever sees the clipped action)."""

from __future__ import annotations

import math

import gymnasium as gym
import torch
import torch.nn.functional as F


class ActionCoding:
    def __init__(self, space: gym.Space, device: torch.device, method: str) -> None:
        if isinstance(space, gym.spaces.Discrete):
            self.discrete = True
            self.dim = int(space.n)
            self.start = int(space.start)
            self.event_ndim = 0
        elif isinstance(space, gym.spaces.Box):
            self.discrete = False
            self.dim = math.prod(space.shape)
            self.event_ndim = len(space.shape)
            self.low = torch.as_tensor(space.low, dtype=torch.float32, device=device).flatten()
            self.high = torch.as_tensor(space.high, dtype=torch.float32, device=device).flatten()
        else:
            raise TypeError(f"{method} supports Discrete and Box action spaces, not {space}")
        self.device = device
        #: the dtype and trailing shape of what :meth:`read` returns
        self.dtype = torch.long if self.discrete else torch.float32
        self.shape: tuple[int, ...] = () if self.discrete else (self.dim,)

    def read(self, actions: torch.Tensor) -> torch.Tensor:
        """Actions with any leading shape, in the env's space: indices from 0 with that
        shape, or clipped ``[..., dim]`` vectors, on the model's device."""
        actions = actions.to(self.device)
        lead = actions.shape[: actions.ndim - self.event_ndim]
        if self.discrete:
            return actions.reshape(lead).long() - self.start
        a = actions.reshape(*lead, -1).float()
        return torch.maximum(torch.minimum(a, self.high), self.low)

    def encode(self, a: torch.Tensor) -> torch.Tensor:
        """What a network takes in: one-hot indices, or the vectors as they are."""
        return F.one_hot(a, self.dim).float() if self.discrete else a
