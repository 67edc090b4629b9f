"""Exploration noise for deterministic policies (DDPG), vectorised over envs and action dims.

Both processes draw from their own seeded numpy Generator, so the training RNG is untouched
and a checkpoint (``state_dict``: the process state and the Generator's) resumes the same
sequence. Values are in the policy's normalised units (the action half-range is 1); the
learner scales them to the Box.
"""

from __future__ import annotations

from typing import Any

import numpy as np


class GaussianNoise:
    """Independent ``N(0, sigma^2)`` per step: no state, only the RNG."""

    def __init__(self, num_envs: int, dim: int, sigma: float, seed: int | None = None) -> None:
        self.shape = (num_envs, dim)
        self.sigma = float(sigma)
        self.rng = np.random.default_rng(seed)

    def reset(self, mask: np.ndarray | None = None) -> None:
        """Nothing to forget between episodes."""

    def sample(self) -> np.ndarray:
        return self.sigma * self.rng.standard_normal(self.shape, dtype=np.float32)

    @property
    def stationary_std(self) -> float:
        return self.sigma

    def state_dict(self) -> dict[str, Any]:
        return {"rng": self.rng.bit_generator.state}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.rng.bit_generator.state = state["rng"]


class OrnsteinUhlenbeckNoise:
    """The Euler-Maruyama discretisation of an Ornstein-Uhlenbeck process,

        x <- x + theta (mu - x) dt + sigma sqrt(dt) eps,   eps ~ N(0, I),

    temporally correlated noise that lets an inert system (a pendulum, a car on a hill) drift
    further than white noise of the same size would (Lillicrap et al. 2015). Its stationary
    variance is sigma^2 / (theta (2 - theta dt)), i.e. about sigma^2 / (2 theta) for small dt.
    ``dt`` defaults to OpenAI Baselines' (and Stable-Baselines3's) 1e-2.
    """

    def __init__(self, num_envs: int, dim: int, sigma: float, theta: float = 0.15, dt: float = 1e-2,
                 mu: float = 0.0, seed: int | None = None) -> None:
        self.shape = (num_envs, dim)
        self.sigma, self.theta, self.dt, self.mu = float(sigma), float(theta), float(dt), float(mu)
        # Precomputed once: the step is x = decay * x + drift + scale * eps.
        self._decay = np.float32(1.0 - self.theta * self.dt)
        self._drift = np.float32(self.theta * self.mu * self.dt)
        self._scale = np.float32(self.sigma * np.sqrt(self.dt))
        self.rng = np.random.default_rng(seed)
        self.x = np.full(self.shape, self.mu, dtype=np.float32)
        self._eps = np.empty(self.shape, dtype=np.float32)

    def reset(self, mask: np.ndarray | None = None) -> None:
        """Back to ``mu`` for the envs in ``mask`` (a boolean ``[N]``; None: all of them), whose
        episodes start: one episode's drift must not carry into the next."""
        if mask is None:
            self.x.fill(self.mu)
        else:
            self.x[np.asarray(mask, dtype=bool)] = self.mu

    def sample(self) -> np.ndarray:
        """One step of the process; the returned array is the state itself (copy to keep it)."""
        self.rng.standard_normal(out=self._eps, dtype=np.float32)
        x = self.x
        x *= self._decay
        if self._drift:
            x += self._drift
        self._eps *= self._scale
        x += self._eps
        return x

    @property
    def stationary_std(self) -> float:
        return self.sigma / float(np.sqrt(self.theta * (2.0 - self.theta * self.dt)))

    def state_dict(self) -> dict[str, Any]:
        return {"x": self.x.copy(), "rng": self.rng.bit_generator.state}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.x[...] = state["x"]
        self.rng.bit_generator.state = state["rng"]


def make_noise(kind: str, num_envs: int, dim: int, sigma: float, theta: float = 0.15,
               dt: float = 1e-2, seed: int | None = None) -> OrnsteinUhlenbeckNoise | GaussianNoise | None:
    """``"ou"``, ``"gaussian"`` or ``"none"`` (None: the policy acts as it is)."""
    if kind == "ou":
        return OrnsteinUhlenbeckNoise(num_envs, dim, sigma, theta, dt, seed=seed)
    if kind == "gaussian":
        return GaussianNoise(num_envs, dim, sigma, seed=seed)
    if kind == "none":
        return None
    raise ValueError(f"no noise {kind!r}: 'ou', 'gaussian' or 'none'")
