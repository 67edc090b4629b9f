"""``gym:``: any Gymnasium-registered id (classic control, Box2D and MuJoCo where their extras
are installed), with Box or Discrete actions and Box observations. Registered ids this suite
cannot train (tabular ones, MuJoCo's v2/v3, JAX envs, a missing extra) are named with why by
:func:`unavailable` before any env is made.

Exploration maps need a probe; one is declared for the ids below (:data:`PROBES`), and any
other id trains without maps. Success is declared per id too (:data:`SUCCESS`); elsewhere
success is simply not reported.
"""

from __future__ import annotations

import importlib.util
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


MUJOCO_INSTALL = "pip install 'explab[mujoco]'"
BOX2D_INSTALL = "pip install swig, then pip install 'gymnasium[box2d]'"


def unavailable(env_id: str) -> str | None:
    """Why a registered id cannot be trained by this suite, with the fix; None where its
    registration tells of no obstacle (its spaces are checked when an env is made)."""
    spec = gym.registry.get(env_id)
    if spec is None:
        return None
    entry = spec.entry_point
    if callable(entry):
        fn = getattr(entry, "__name__", "")
        if "mujoco_py" in fn:
            return ("Gymnasium's v2/v3 MuJoCo ids need mujoco-py, which no longer installs; train the "
                    f"same task's -v5 (or -v4) id, with `{MUJOCO_INSTALL}`")
        if "shimmy" in fn:
            return "it wraps an old OpenAI Gym env through shimmy; register your env with Gymnasium instead"
        return None
    module = entry.split(":")[0]
    if module.startswith("gymnasium.envs.toy_text"):
        return "its observations are Discrete (or a Tuple of them), a tabular task; the gym suite takes Box observations"
    if module.startswith(("gymnasium.envs.phys2d", "gymnasium.envs.tabular")):
        return "it is a functional JAX env; explab steps numpy envs (use its plain Gymnasium id)"
    if module.startswith("gymnasium.envs.box2d") and importlib.util.find_spec("Box2D") is None:
        return f"it needs Box2D, which is not installed: {BOX2D_INSTALL}"
    if module.startswith("gymnasium.envs.mujoco") and importlib.util.find_spec("mujoco") is None:
        return f"it needs MuJoCo, which is not installed: `{MUJOCO_INSTALL}`"
    return None


@dataclass
class GymConfig:
    """The ``gym.`` section."""

    # Bins along each axis of a declared probe's map.
    probe_bins: int = 40
    # Rescale each Box observation dimension with finite bounds linearly onto [-1, 1] (the
    # agent, its bonus model and the evaluator all see the scaled vector; dimensions with an
    # infinite bound are passed through). MountainCar's position (~1) and velocity (~0.07)
    # then weigh alike in an MLP. A declared probe still bins the original quantities.
    scale_obs: bool = False

    def check(self, cfg: Any) -> None:
        if self.probe_bins <= 0:
            raise ConfigError(f"config key 'gym.probe_bins' must be positive, got {self.probe_bins}")


class ObsScaling:
    """The affine map of a Box's finite dimensions onto [-1, 1] (``scale_obs``), and back.
    Dimensions with an infinite bound map to themselves."""

    def __init__(self, space: gym.spaces.Box) -> None:
        low = space.low.astype(np.float64)
        high = space.high.astype(np.float64)
        finite = np.isfinite(low) & np.isfinite(high) & (high > low)
        self.offset = np.where(finite, (high + low) / 2, 0.0)
        self.half_range = np.where(finite, (high - low) / 2, 1.0)
        self.space = gym.spaces.Box(
            np.where(finite, -1.0, low).astype(space.dtype),
            np.where(finite, 1.0, high).astype(space.dtype),
            dtype=space.dtype,
        )
        self.dtype = space.dtype

    def scale(self, obs: np.ndarray) -> np.ndarray:
        return ((np.asarray(obs, np.float64) - self.offset) / self.half_range).astype(self.dtype)

    def unscale(self, obs: np.ndarray) -> np.ndarray:
        """Original units of ``[..., *shape]`` scaled observations."""
        return np.asarray(obs, np.float64) * self.half_range + self.offset


class GymAdapter(gym.Wrapper):
    """``info["is_success"]`` at episode ends where the id declares success, a picklable
    ``state`` for envs whose state is plain Python and numpy (classic control), and the
    optional rescaling of observations onto [-1, 1] (:class:`ObsScaling`)."""

    def __init__(self, env: gym.Env, env_id: str, scale_obs: bool = False) -> None:
        super().__init__(env)
        self.success = SUCCESS.get(env_id)
        self.ep_return = 0.0
        self.scaling = ObsScaling(env.observation_space) if scale_obs else None
        if self.scaling is not None:
            self.observation_space = self.scaling.space

    def _obs(self, obs: Any) -> Any:
        return obs if self.scaling is None else self.scaling.scale(obs)

    def reset(self, **kwargs: Any) -> tuple[Any, dict]:
        self.ep_return = 0.0
        obs, info = self.env.reset(**kwargs)
        return self._obs(obs), info

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.ep_return += float(reward)
        if self.success is not None and (terminated or truncated):
            info["is_success"] = bool(self.success(terminated, truncated, self.ep_return))
        return self._obs(obs), float(reward), terminated, truncated, info

    @property
    def state(self) -> bytes:
        return pickle.dumps((self.env, self.ep_return))

    @state.setter
    def state(self, blob: bytes) -> None:
        from explab.core.safe_pickle import safe_loads

        self.env, self.ep_return = safe_loads(blob, GymSuite.state_modules)


def make_gym(env_id: str, max_episode_steps: int | None = None, render_mode: str | None = None,
             scale_obs: bool = False) -> gym.Env:
    kwargs: dict[str, Any] = {}
    if max_episode_steps is not None:
        kwargs["max_episode_steps"] = max_episode_steps
    if render_mode is not None:
        kwargs["render_mode"] = render_mode
    reason = unavailable(env_id)
    if reason is not None:
        raise ConfigError(f"config key 'env.id': gym:{env_id} cannot be trained: {reason}")
    try:
        env = gym.make(env_id, **kwargs)
    except (gym.error.DependencyNotInstalled, ImportError) as err:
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
    return GymAdapter(env, env_id, scale_obs)


class ScaledBinnedProbe(BinnedProbe):
    """A :class:`BinnedProbe` on observations scaled by ``scale_obs``: it maps them back to
    the original units first, so its bins, extent and labels are those of the raw quantities."""

    def __init__(self, scaling: ObsScaling, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.scaling = scaling

    def _bin(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs)
        return super()._bin(self.scaling.unscale(obs.reshape(len(obs), -1)))


@SUITES.register()
class GymSuite(Suite):
    name = "gym"
    config_class = GymConfig
    description = ("any Gymnasium id with Box observations and Box or Discrete actions (classic "
                   f"control; MuJoCo with `{MUJOCO_INSTALL}`; Box2D with {BOX2D_INSTALL})")

    def ids(self, cfg: Any = None) -> list[str]:
        return sorted(k for k in gym.registry if not k.startswith(("MiniGrid-", "BabyAI-")))

    def unavailable(self, name: str) -> str | None:
        return unavailable(name)

    def snapshot(self, cfg: Any) -> bool:
        spec = gym.spec(split_env_id(cfg.env.id)[1])
        entry = spec.entry_point if isinstance(spec.entry_point, str) else ""
        return entry.startswith(("gymnasium.envs.classic_control", "gymnasium.envs.toy_text"))

    def _factory(self, cfg: Any, render_mode: str | None = None) -> Callable[[], gym.Env]:
        return partial(make_gym, split_env_id(cfg.env.id)[1], cfg.env.max_episode_steps, render_mode,
                       cfg.gym.scale_obs)

    def make_vector_env(self, cfg: Any, num_envs: int, mode: str | None = None) -> gym.vector.VectorEnv:
        return vectorize([self._factory(cfg)] * num_envs, mode or cfg.env.vectorization, cfg.env.num_workers)

    def make_env(self, cfg: Any, render_mode: str | None = None) -> gym.Env:
        return self._factory(cfg, render_mode)()

    def probe(self, cfg: Any, envs: gym.vector.VectorEnv) -> Probe | None:
        env_id = split_env_id(cfg.env.id)[1]
        spec = PROBES.get(env_id)
        if spec is None:
            return None
        if cfg.gym.scale_obs:
            raw = gym.make(env_id)  # the unscaled space, which the envs' scaling came from
            scaling = ObsScaling(raw.observation_space)
            raw.close()
            return ScaledBinnedProbe(scaling, **spec, bins=cfg.gym.probe_bins)
        return BinnedProbe(**spec, bins=cfg.gym.probe_bins)
