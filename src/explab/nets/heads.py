"""Policy heads, chosen from the action space: categorical for Discrete, diagonal Gaussian
for Box. Each samples an action with its log-probability, scores given actions, and turns a
sampled action into what the environment takes."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import torch
from torch import nn

from explab.nets.encoders import layer_init

_LOG_SQRT_2PI = 0.5 * math.log(2 * math.pi)


class CategoricalHead(nn.Module):
    #: where samples are drawn from (None: torch's global generator)
    generator: torch.Generator | None = None

    def __init__(self, feat: int, n: int, start: int = 0) -> None:
        super().__init__()
        self.logits = layer_init(nn.Linear(feat, n), gain=0.01)
        self.start = start

    def sample(self, feat: torch.Tensor, deterministic: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
        logp_all = torch.log_softmax(self.logits(feat), dim=-1)
        if deterministic:
            action = logp_all.argmax(-1)
        else:
            action = torch.multinomial(logp_all.exp(), 1, generator=self.generator).squeeze(-1)
        return action, logp_all.gather(-1, action.unsqueeze(-1)).squeeze(-1)

    def log_prob_entropy(self, feat: torch.Tensor, actions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        # By hand rather than torch.distributions.Categorical: the same numbers without its
        # argument checks, which cost more than the small network itself at these sizes.
        logp_all = torch.log_softmax(self.logits(feat), dim=-1)
        return logp_all.gather(-1, actions.unsqueeze(-1)).squeeze(-1), -(logp_all.exp() * logp_all).sum(-1)

    def env_action(self, action: torch.Tensor) -> np.ndarray:
        return action.numpy() + self.start if self.start else action.numpy()


class GaussianHead(nn.Module):
    """A diagonal Gaussian with a learned, state-independent log-std. The sample is clipped to
    the bounds only on its way to the environment; its log-probability, stored and trained on,
    is that of the unclipped sample (as in Stable-Baselines3 and CleanRL)."""

    generator: torch.Generator | None = None

    def __init__(self, feat: int, space: gym.spaces.Box, log_std_init: float = 0.0) -> None:
        super().__init__()
        dim = int(np.prod(space.shape))
        self.shape = tuple(space.shape)
        self.mean = layer_init(nn.Linear(feat, dim), gain=0.01)
        self.log_std = nn.Parameter(torch.full((dim,), float(log_std_init)))
        self.low = space.low.astype(np.float32)
        self.high = space.high.astype(np.float32)

    def _log_prob(self, mean: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        z = (actions - mean) * torch.exp(-self.log_std)
        return (-0.5 * z.pow(2) - self.log_std - _LOG_SQRT_2PI).sum(-1)

    def sample(self, feat: torch.Tensor, deterministic: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
        mean = self.mean(feat)
        if deterministic:
            action = mean
        else:
            noise = torch.randn(mean.shape, generator=self.generator, dtype=mean.dtype, device=mean.device)
            action = mean + noise * self.log_std.exp()
        return action, self._log_prob(mean, action)

    def log_prob_entropy(self, feat: torch.Tensor, actions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        mean = self.mean(feat)
        entropy = (0.5 + _LOG_SQRT_2PI + self.log_std).sum().expand(mean.shape[:-1])
        return self._log_prob(mean, actions), entropy

    def env_action(self, action: torch.Tensor) -> np.ndarray:
        a = action.numpy().reshape(len(action), *self.shape)
        return np.clip(a, self.low, self.high)


def build_head(feat: int, space: gym.Space, log_std_init: float = 0.0) -> nn.Module:
    if isinstance(space, gym.spaces.Discrete):
        return CategoricalHead(feat, int(space.n), int(space.start))
    if isinstance(space, gym.spaces.Box):
        return GaussianHead(feat, space, log_std_init)
    raise TypeError(f"no policy head for {space}: explab's policies take Discrete or Box actions")


def action_layout(space: gym.Space) -> tuple[tuple[int, ...], torch.dtype]:
    """The shape (per env) and dtype in which a rollout stores actions of this space."""
    if isinstance(space, gym.spaces.Discrete):
        return (), torch.long
    if isinstance(space, gym.spaces.Box):
        return (int(np.prod(space.shape)),), torch.float32
    raise TypeError(f"explab's rollouts store Discrete or Box actions, not {space}")


def random_actions(space: gym.Space, rng: np.random.Generator, n: int) -> np.ndarray:
    """``n`` uniform actions drawn from ``rng`` within the space (for warm-up, the random agent)."""
    if isinstance(space, gym.spaces.Discrete):
        return space.start + rng.integers(int(space.n), size=n)
    if isinstance(space, gym.spaces.Box):
        return rng.uniform(space.low, space.high, size=(n, *space.shape)).astype(space.dtype)
    raise TypeError(f"no random actions for {space}")
