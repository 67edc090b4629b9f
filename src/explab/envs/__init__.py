"""Environment suites behind one id scheme, ``suite:EnvId``, and their vectorisation."""

from __future__ import annotations

import difflib
import os
from collections.abc import Callable
from typing import TYPE_CHECKING

import gymnasium as gym

from explab.errors import ConfigError

if TYPE_CHECKING:
    from explab.config import EnvConfig

SUITES = ("minigrid",)


def split_env_id(env_id: str) -> tuple[str, str]:
    """``"minigrid:MiniGrid-Empty-5x5-v0"`` -> ``("minigrid", "MiniGrid-Empty-5x5-v0")``."""
    if ":" in env_id:
        suite, name = env_id.split(":", 1)
    elif env_id.startswith(("MiniGrid-", "BabyAI-")):
        suite, name = "minigrid", env_id
    else:
        raise ConfigError(
            f"config key 'env.id': '{env_id}' has no suite prefix. Write it as suite:EnvId, "
            f"e.g. minigrid:MiniGrid-DoorKey-5x5-v0 (suites: {', '.join(SUITES)})"
        )
    if suite not in SUITES:
        raise ConfigError(
            f"config key 'env.id': unknown suite '{suite}'. Suites: {', '.join(SUITES)}"
        )
    return suite, name


def usable_cores() -> int:
    """The cores this process may run on (its affinity mask where the OS has one)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not on Linux
        return os.cpu_count() or 1


def is_pixel_obs(env_cfg: EnvConfig) -> bool:
    """Whether observations are rendered images (encoders and bonus models treat them so)."""
    return env_cfg.obs in ("rgb", "full_rgb")


def _registered(backend: str) -> list[str]:
    if backend == "envpool":
        try:
            from explab.envs.envpool_backend import registered_ids
        except ImportError:
            raise ConfigError(
                "config key 'env.backend': envpool is not installed. "
                "Install it with `pip install 'explab[envpool]'`, or use env.backend=gymnasium"
            ) from None
        return registered_ids()
    from explab.envs.minigrid import registered_ids

    return registered_ids()


def list_env_ids(suite: str = "minigrid", backend: str = "gymnasium") -> list[str]:
    return [f"{suite}:{i}" for i in _registered(backend)]


def check_env_id(env_id: str, backend: str = "gymnasium") -> None:
    suite, name = split_env_id(env_id)
    ids = _registered(backend)
    if name not in ids:
        close = difflib.get_close_matches(name, ids, n=3)
        hint = f" Did you mean {', '.join(f'{suite}:{c}' for c in close)}?" if close else ""
        where = " on the envpool backend" if backend == "envpool" else ""
        raise ConfigError(
            f"config key 'env.id': unknown environment '{env_id}'{where}.{hint} "
            "Run `explab list envs` for all ids."
        )


def check_env_config(env_cfg: EnvConfig) -> None:
    """Checks across env keys: the id on its backend, and what that backend can render."""
    check_env_id(env_cfg.id, env_cfg.backend)
    if env_cfg.backend == "envpool" and not (
        env_cfg.obs == "symbolic" or (env_cfg.obs == "rgb" and env_cfg.render == "atlas")
    ):
        raise ConfigError(
            f"config key 'env.obs': envpool's MiniGrid gives the symbolic view only, so "
            f"env.obs={env_cfg.obs} with env.render={env_cfg.render} cannot run on it. Use "
            "env.obs=symbolic, or env.obs=rgb with env.render=atlas, or env.backend=gymnasium"
        )


def env_factory(env_cfg: EnvConfig) -> Callable[[], gym.Env]:
    """A picklable zero-argument constructor, as vector envs need."""
    from functools import partial

    from explab.envs.minigrid import make_minigrid

    _, name = split_env_id(env_cfg.id)
    return partial(
        make_minigrid,
        name,
        obs=env_cfg.obs,
        layout_seed=env_cfg.layout_seed,
        max_episode_steps=env_cfg.max_episode_steps,
        tile_size=env_cfg.tile_size,
    )


def make_vector_env(
    env_cfg: EnvConfig, num_envs: int | None = None, mode: str | None = None
) -> gym.vector.VectorEnv:
    """Vectorise with same-step autoreset: the returned obs after a done is the new episode's
    first, and the true last observation is in ``info["final_obs"]``, so truncations can
    bootstrap from it."""
    import dataclasses

    from gymnasium.vector import AsyncVectorEnv, AutoresetMode, SyncVectorEnv

    n = num_envs or env_cfg.num_envs
    # With the atlas, the envs step on the symbolic view and the whole batch's pixels are
    # painted from it in one gather (the same pixels as minigrid's renderer, tested).
    atlas = env_cfg.render == "atlas" and env_cfg.obs == "rgb"
    if env_cfg.backend == "envpool":
        from explab.envs.envpool_backend import EnvpoolMiniGrid

        _, name = split_env_id(env_cfg.id)
        # envpool runs its own C++ threads: env.vectorization does not apply.
        venv: gym.vector.VectorEnv = EnvpoolMiniGrid(
            name, n, layout_seed=env_cfg.layout_seed, max_episode_steps=env_cfg.max_episode_steps
        )
    else:
        step_cfg = dataclasses.replace(env_cfg, obs="symbolic") if atlas else env_cfg
        fns = [env_factory(step_cfg) for _ in range(n)]
        mode = mode or env_cfg.vectorization
        if mode == "async":
            venv = AsyncVectorEnv(fns, autoreset_mode=AutoresetMode.SAME_STEP, context="fork")
        elif mode == "split":
            from explab.envs.workers import SplitVectorEnv

            venv = SplitVectorEnv(fns, num_workers=env_cfg.num_workers)
        else:
            venv = SyncVectorEnv(fns, autoreset_mode=AutoresetMode.SAME_STEP)
    if atlas:
        from explab.envs.atlas import AtlasPixels

        venv = AtlasPixels(venv, tile_size=env_cfg.tile_size, view="partial")
    return venv
