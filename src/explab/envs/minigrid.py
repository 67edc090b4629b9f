"""Gymnasium MiniGrid as an explab suite: observation modes, fixed layouts, positions, state."""

from __future__ import annotations

import pickle
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from typing import Any, Literal

import gymnasium as gym
import numpy as np

from explab.envs.probe import GridProbe, Probe
from explab.envs.suite import Suite, split_env_id, vectorize
from explab.errors import ConfigError
from explab.registry import SUITES

OBS_MODES = ("symbolic", "rgb", "full", "full_rgb")


def _register() -> None:
    import minigrid  # noqa: F401  (registers the MiniGrid-* ids)

    import explab.envs.thesis_grids  # noqa: F401  (registers the thesis's own MiniGrid-* ids)


def registered_ids() -> list[str]:
    _register()

    return sorted(k for k in gym.registry if k.startswith(("MiniGrid-", "BabyAI-")))


class MiniGridAdapter(gym.Wrapper):
    """Adds what exploration research needs on top of a MiniGrid env.

    - ``layout_seed`` resets every episode with one seed, so the layout never changes.
    - ``info["agent_pos"]`` is the agent's cell after every reset and step.
    - ``info["is_success"]`` marks an episode that ended by reaching the goal (reward > 0).
    - ``state`` pickles the whole inner env, which makes an interrupted run resume exactly.
    """

    def __init__(self, env: gym.Env, layout_seed: int | None) -> None:
        super().__init__(env)
        self.layout_seed = layout_seed

    def _pos(self) -> np.ndarray:
        return np.asarray(self.env.unwrapped.agent_pos, dtype=np.int64)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[Any, dict]:
        if self.layout_seed is not None:
            seed = self.layout_seed
        obs, info = self.env.reset(seed=seed, options=options)
        info["agent_pos"] = self._pos()
        return obs, info

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        info["agent_pos"] = self._pos()
        if terminated or truncated:
            info["is_success"] = bool(terminated and reward > 0)
        return obs, float(reward), terminated, truncated, info

    @property
    def state(self) -> bytes:
        return pickle.dumps(self.env)

    @state.setter
    def state(self, blob: bytes) -> None:
        # A checkpoint may come from anywhere: unpickle with an allowlist, so a crafted blob
        # is refused (CheckpointError naming the global) instead of running its code.
        from explab.core.safe_pickle import MINIGRID_MODULES, safe_loads
        from explab.envs.fast_obs import install_fast_obs
        from explab.errors import CheckpointError

        env = safe_loads(blob, MINIGRID_MODULES)
        if not isinstance(env, gym.Env):
            raise CheckpointError(f"a saved env state holds a {type(env).__name__}, not a Gymnasium env")
        install_fast_obs(env)  # a state saved before explab had it
        self.env = env

    def layout(self, tile_size: int = 16) -> dict[str, Any]:
        """The current layout: walls, start, goal and a top-down picture, for exploration maps."""
        from explab.envs.grid_layout import grid_layout

        base = self.env.unwrapped
        layout = grid_layout(base.grid, base.agent_pos, tile_size)
        if getattr(base, "spiral_cells", None) is not None:  # the thesis's double spiral
            layout["spiral_cells"] = np.stack([np.asarray(c, bool) for c in base.spiral_cells])
            layout["spiral_centres"] = np.asarray(base.spiral_centres, dtype=np.int64)
        return layout


def make_minigrid(
    env_id: str,
    obs: str = "symbolic",
    layout_seed: int | None = 1,
    max_episode_steps: int | None = None,
    tile_size: int = 8,
    render_mode: str | None = None,
) -> gym.Env:
    _register()  # also in worker processes, which build envs from this function alone
    from minigrid.wrappers import (
        FullyObsWrapper,
        ImgObsWrapper,
        RGBImgObsWrapper,
        RGBImgPartialObsWrapper,
    )

    from explab.envs.fast_obs import install_fast_obs

    kwargs: dict[str, Any] = {} if max_episode_steps is None else {"max_steps": max_episode_steps}
    if render_mode is not None:
        kwargs["render_mode"] = render_mode
    env = gym.make(env_id, **kwargs)
    install_fast_obs(env)  # the same symbolic view as minigrid's gen_obs, faster (tested)
    if obs == "rgb":
        env = RGBImgPartialObsWrapper(env, tile_size=tile_size)
    elif obs == "full":
        env = FullyObsWrapper(env)
    elif obs == "full_rgb":
        env = RGBImgObsWrapper(env, tile_size=tile_size)
    env = ImgObsWrapper(env)
    return MiniGridAdapter(env, layout_seed=layout_seed)


@dataclass
class MiniGridConfig:
    """The ``minigrid.`` section."""

    obs: Literal["symbolic", "rgb", "full", "full_rgb"] = "symbolic"
    # An int resets every episode with that seed, so the layout never changes (the thesis
    # uses 1); None draws a new layout every episode, as MiniGrid's benchmarks do.
    layout_seed: int | None = None
    # "envpool" steps built-in MiniGrid ids in C++ (symbolic only, its own layouts per seed).
    backend: Literal["gymnasium", "envpool"] = "gymnasium"
    # How the rgb view is drawn: "atlas" paints the whole batch from the symbolic view with a
    # tile atlas of minigrid's own tiles (identical pixels, tested); "minigrid" calls its
    # renderer once per env and step. full_rgb always uses minigrid's renderer.
    render: Literal["minigrid", "atlas"] = "atlas"
    tile_size: int = 8
    # "thesis_cnn": the agents see the pixels through the RND thesis's fixed, untrained CNN
    # (conv 32x8/4, conv 64x4/2, ReLUs, flatten; explab.envs.features) as flat float32
    # features. Needs obs rgb or full_rgb.
    features: Literal["none", "thesis_cnn"] = "none"
    # The seed of that network's weights; None: the run's seed.
    features_seed: int | None = None

    def check(self, cfg: Any) -> None:
        if self.features != "none" and self.obs not in ("rgb", "full_rgb"):
            raise ConfigError(
                f"config key 'minigrid.features': {self.features} reads pixels, but "
                f"minigrid.obs={self.obs} gives none. Use minigrid.obs=rgb or "
                "minigrid.obs=full_rgb, or minigrid.features=none"
            )
        if self.backend == "envpool" and not (
            self.obs == "symbolic" or (self.obs == "rgb" and self.render == "atlas")
        ):
            raise ConfigError(
                f"config key 'minigrid.obs': envpool's MiniGrid gives the symbolic view only, so "
                f"minigrid.obs={self.obs} with minigrid.render={self.render} cannot run on it. Use "
                "minigrid.obs=symbolic, or minigrid.obs=rgb with minigrid.render=atlas, or "
                "minigrid.backend=gymnasium"
            )


def env_factory(cfg: Any, render_mode: str | None = None, obs: str | None = None) -> Callable[[], gym.Env]:
    """A picklable zero-argument constructor, as vector envs need."""
    mg = cfg.minigrid
    return partial(
        make_minigrid,
        split_env_id(cfg.env.id)[1],
        obs=obs or mg.obs,
        layout_seed=mg.layout_seed,
        max_episode_steps=cfg.env.max_episode_steps,
        tile_size=mg.tile_size,
        render_mode=render_mode,
    )


@SUITES.register()
class MiniGridSuite(Suite):
    """Gymnasium MiniGrid and BabyAI; envpool's C++ MiniGrid as a second backend."""

    name = "minigrid"
    config_class = MiniGridConfig
    state_modules = ("minigrid", "gymnasium", "numpy", "explab.envs")
    description = "any Gymnasium MiniGrid / BabyAI id"

    def ids(self, cfg: Any = None) -> list[str]:
        backend = cfg.minigrid.backend if cfg is not None else "gymnasium"
        if backend == "envpool":
            try:
                from explab.envs.envpool_backend import registered_ids as envpool_ids
            except ImportError:
                raise ConfigError(
                    "config key 'minigrid.backend': envpool is not installed. Install it with "
                    "`pip install 'explab[envpool]'`, or use minigrid.backend=gymnasium"
                ) from None
            return envpool_ids()
        return registered_ids()

    def where(self, cfg: Any) -> str:
        return " on the envpool backend" if cfg.minigrid.backend == "envpool" else ""

    def pixels(self, cfg: Any) -> bool:
        # Through the thesis CNN the agents see flat features, not pixels.
        return cfg.minigrid.obs in ("rgb", "full_rgb") and cfg.minigrid.features == "none"

    def snapshot(self, cfg: Any) -> bool:
        return cfg.minigrid.backend == "gymnasium"

    def make_vector_env(self, cfg: Any, num_envs: int, mode: str | None = None) -> gym.vector.VectorEnv:
        mg = cfg.minigrid
        # With the atlas, the envs step on the symbolic view and the whole batch's pixels are
        # painted from it in one gather (the same pixels as minigrid's renderer, tested).
        atlas = mg.render == "atlas" and mg.obs == "rgb"
        if mg.backend == "envpool":
            from explab.envs.envpool_backend import EnvpoolMiniGrid

            # envpool runs its own C++ threads: env.vectorization does not apply.
            venv: gym.vector.VectorEnv = EnvpoolMiniGrid(
                split_env_id(cfg.env.id)[1], num_envs, layout_seed=mg.layout_seed,
                max_episode_steps=cfg.env.max_episode_steps,
            )
        else:
            fn = env_factory(cfg, obs="symbolic" if atlas else None)
            venv = vectorize([fn] * num_envs, mode or cfg.env.vectorization, cfg.env.num_workers)
        if atlas:
            from explab.envs.atlas import AtlasPixels

            venv = AtlasPixels(venv, tile_size=mg.tile_size, view="partial")
        if mg.features == "thesis_cnn":
            from explab.envs.features import FrozenFeatures, features_seed

            venv = FrozenFeatures(venv, seed=features_seed(cfg))
        return venv

    def make_env(self, cfg: Any, render_mode: str | None = None) -> gym.Env:
        env = env_factory(cfg, render_mode=render_mode)()
        if cfg.minigrid.features == "thesis_cnn":
            from explab.envs.features import FrozenFeaturesObs, features_seed

            env = FrozenFeaturesObs(env, seed=features_seed(cfg))
        return env

    def probe(self, cfg: Any, envs: gym.vector.VectorEnv) -> Probe | None:
        return GridProbe(envs.call("layout")[0])
