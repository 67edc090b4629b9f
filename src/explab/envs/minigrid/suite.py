"""The ``minigrid:`` suite and its ``minigrid.`` section: Gymnasium MiniGrid and BabyAI ids
(and the thesis's own), with envpool's C++ MiniGrid as a second backend."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from types import SimpleNamespace
from typing import Any, Literal

import gymnasium as gym

from explab.envs.minigrid.env import STATE_MODULES, make_minigrid, registered_ids
from explab.envs.probe import GridProbe, Probe
from explab.envs.suite import Suite, split_env_id
from explab.envs.vector import vectorize
from explab.errors import ConfigError, ExplabError
from explab.registry import SUITES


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
    # (conv 32x8/4, conv 64x4/2, ReLUs, flatten; explab.envs.minigrid.features) as flat float32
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


#: what ``ids`` reads of a config, for the envpool backend's ids
_ENVPOOL = SimpleNamespace(minigrid=SimpleNamespace(backend="envpool"))


@SUITES.register()
class MiniGridSuite(Suite):
    """Gymnasium MiniGrid and BabyAI; envpool's C++ MiniGrid as a second backend."""

    name = "minigrid"
    config_class = MiniGridConfig
    state_modules = STATE_MODULES
    description = "any Gymnasium MiniGrid / BabyAI id"

    def ids(self, cfg: Any = None) -> list[str]:
        backend = cfg.minigrid.backend if cfg is not None else "gymnasium"
        if backend == "envpool":
            try:
                from explab.envs.minigrid.envpool_backend import registered_ids as envpool_ids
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
            from explab.envs.minigrid.envpool_backend import EnvpoolMiniGrid

            # envpool runs its own C++ threads: env.vectorization does not apply.
            venv: gym.vector.VectorEnv = EnvpoolMiniGrid(
                split_env_id(cfg.env.id)[1], num_envs, layout_seed=mg.layout_seed,
                max_episode_steps=cfg.env.max_episode_steps,
            )
        else:
            fn = env_factory(cfg, obs="symbolic" if atlas else None)
            venv = vectorize([fn] * num_envs, mode or cfg.env.vectorization, cfg.env.num_workers)
        if atlas:
            from explab.envs.minigrid.atlas import AtlasPixels

            venv = AtlasPixels(venv, tile_size=mg.tile_size, view="partial")
        if mg.features == "thesis_cnn":
            from explab.envs.minigrid.features import FrozenFeatures, features_seed

            venv = FrozenFeatures(venv, seed=features_seed(cfg))
        return venv

    def make_env(self, cfg: Any, render_mode: str | None = None) -> gym.Env:
        env = env_factory(cfg, render_mode=render_mode)()
        if cfg.minigrid.features == "thesis_cnn":
            from explab.envs.minigrid.features import FrozenFeaturesObs, features_seed

            env = FrozenFeaturesObs(env, seed=features_seed(cfg))
        return env

    def probe(self, cfg: Any, envs: gym.vector.VectorEnv) -> Probe | None:
        return GridProbe(envs.call("layout")[0])

    def list_notes(self) -> list[str]:
        try:
            n = len(self.ids(_ENVPOOL))
        except ExplabError:
            return ["minigrid.backend=envpool needs `pip install 'explab[envpool]'`"]
        return [(f"{n} MiniGrid ids also run on minigrid.backend=envpool, in C++, symbolic view; "
                 "the `explab[envpool]` extra")]

    def overlap_unsupported(self, cfg: Any) -> str | None:
        # envpool steps its envs in its own C++ threads, in this process
        return "minigrid.backend=envpool" if cfg.minigrid.backend == "envpool" else None

    def warm_start_mismatch(self, theirs: dict[str, Any], ours: dict[str, Any]) -> str | None:
        # The thesis CNN is part of what the weights were trained on: the same network must feed them.
        t, o = _features(theirs), _features(ours)
        if t == o:
            return None
        return (f"the source's observations went through minigrid.features={t[0]} (seed "
                f"{t[1]}), this run's through {o[0]} (seed {o[1]}); set "
                "minigrid.features and minigrid.features_seed as the source had them")


def _features(cfg: dict[str, Any]) -> tuple[str, int | None]:
    """The fixed network between the env and the agent in a resolved config (a dict), and its seed."""
    mg = cfg.get("minigrid") or {}
    kind = mg.get("features", "none")
    seed = mg.get("features_seed")
    return kind, (None if kind == "none" else int(cfg.get("seed", 0) if seed is None else seed))
