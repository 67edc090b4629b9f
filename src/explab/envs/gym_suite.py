"""``gym:``: any Gymnasium-registered id (classic control, Box2D and MuJoCo where their extras
are installed), with Box or Discrete actions and Box observations.

Exploration maps need a probe; one is declared for the ids below (:data:`PROBES`), and any
other id trains without maps. Success is declared per id too (:data:`SUCCESS`); elsewhere
success is simply not reported.
"""

from __future__ import annotations

import pickle
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from typing import Any

import gymnasium as gym
import numpy as np

from explab.envs.probe import BinnedProbe, Probe
from explab.envs.suite import Suite, split_env_id, vectorize
from explab.errors import ConfigError
from explab.registry import SUITES

_MOUNTAINCAR = {"dims": (0, 1), "low": (-1.2, -0.07), "high": (0.6, 0.07), "labels": ("position", "velocity")}

#: id -> BinnedProbe arguments (two observation dimensions, their ranges and names)
PROBES: dict[str, dict[str, Any]] = {
    "MountainCar-v0": _MOUNTAINCAR,
    "MountainCarContinuous-v0": _MOUNTAINCAR,
    "Pendulum-v1": {"dims": (0, 2), "low": (-1.0, -8.0), "high": (1.0, 8.0), "labels": ("cos(angle)", "angular velocity")},
}

#: id -> whether an episode that ended (terminated, truncated, return) was a success
SUCCESS: dict[str, Callable[[bool, bool, float], bool]] = {
    "MountainCar-v0": lambda term, trunc, ret: term,  # reached the flag
    "MountainCarContinuous-v0": lambda term, trunc, ret: term,
    "CartPole-v1": lambda term, trunc, ret: trunc and not term,  # balanced to the time limit
    "Acrobot-v1": lambda term, trunc, ret: term,
    "LunarLander-v3": lambda term, trunc, ret: ret >= 200.0,
    "LunarLanderContinuous-v3": lambda term, trunc, ret: ret >= 200.0,
}


@dataclass
class GymConfig:
    """The ``gym.`` section."""

    # Bins along each axis of a declared probe's map.
    probe_bins: int = 40

    def check(self, cfg: Any) -> None:
        if self.probe_bins <= 0:
            raise ConfigError(f"config key 'gym.probe_bins' must be positive, got {self.probe_bins}")


class GymAdapter(gym.Wrapper):
    """``info["is_success"]`` at episode ends where the id declares success, and a picklable
    ``state`` for envs whose state is plain Python and numpy (classic control)."""

    def __init__(self, env: gym.Env, env_id: str) -> None:
        super().__init__(env)
        self.success = SUCCESS.get(env_id)
        self.ep_return = 0.0

    def reset(self, **kwargs: Any) -> tuple[Any, dict]:
        self.ep_return = 0.0
        return self.env.reset(**kwargs)

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.ep_return += float(reward)
        if self.success is not None and (terminated or truncated):
            info["is_success"] = bool(self.success(terminated, truncated, self.ep_return))
        return obs, float(reward), terminated, truncated, info

    @property
    def state(self) -> bytes:
        return pickle.dumps((self.env, self.ep_return))

    @state.setter
    def state(self, blob: bytes) -> None:
        from explab.core.safe_pickle import safe_loads

        self.env, self.ep_return = safe_loads(blob, GymSuite.state_modules)


def make_gym(env_id: str, max_episode_steps: int | None = None, render_mode: str | None = None) -> gym.Env:
    kwargs: dict[str, Any] = {}
    if max_episode_steps is not None:
        kwargs["max_episode_steps"] = max_episode_steps
    if render_mode is not None:
        kwargs["render_mode"] = render_mode
    try:
        env = gym.make(env_id, **kwargs)
    except gym.error.DependencyNotInstalled as err:
        raise ConfigError(f"config key 'env.id': gym:{env_id} needs a package that is not installed: {err}") from None
    if not isinstance(env.observation_space, gym.spaces.Box):
        raise ConfigError(
            f"config key 'env.id': gym:{env_id} has {type(env.observation_space).__name__} "
            "observations; the gym suite takes Box observations only"
        )
    if not isinstance(env.action_space, (gym.spaces.Box, gym.spaces.Discrete)):
        raise ConfigError(
            f"config key 'env.id': gym:{env_id} has {type(env.action_space).__name__} actions; "
            "explab's policies take Discrete or Box actions"
        )
    return GymAdapter(env, env_id)


@SUITES.register()
class GymSuite(Suite):
    name = "gym"
    config_class = GymConfig
    description = "any Gymnasium id with Box observations (classic control, Box2D, MuJoCo)"

    def ids(self, cfg: Any = None) -> list[str]:
        return sorted(k for k in gym.registry if not k.startswith(("MiniGrid-", "BabyAI-")))

    def snapshot(self, cfg: Any) -> bool:
        spec = gym.spec(split_env_id(cfg.env.id)[1])
        entry = spec.entry_point if isinstance(spec.entry_point, str) else ""
        return entry.startswith(("gymnasium.envs.classic_control", "gymnasium.envs.toy_text"))

    def _factory(self, cfg: Any, render_mode: str | None = None) -> Callable[[], gym.Env]:
        return partial(make_gym, split_env_id(cfg.env.id)[1], cfg.env.max_episode_steps, render_mode)

    def make_vector_env(self, cfg: Any, num_envs: int, mode: str | None = None) -> gym.vector.VectorEnv:
        return vectorize([self._factory(cfg)] * num_envs, mode or cfg.env.vectorization, cfg.env.num_workers)

    def make_env(self, cfg: Any, render_mode: str | None = None) -> gym.Env:
        return self._factory(cfg, render_mode)()

    def probe(self, cfg: Any, envs: gym.vector.VectorEnv) -> Probe | None:
        spec = PROBES.get(split_env_id(cfg.env.id)[1])
        return None if spec is None else BinnedProbe(**spec, bins=cfg.gym.probe_bins)
