"""EnvPool's C++ MiniGrid behind the same vector-env API as the Gymnasium backend.

:class:`EnvpoolMiniGrid` wraps ``envpool.make(name, env_type="gymnasium", ...)`` (envpool
1.2.5) for the built-in ``MiniGrid-*`` / ``BabyAI-*`` ids and presents what
``gymnasium.vector.SyncVectorEnv(..., autoreset_mode=SAME_STEP)`` over
:func:`explab.envs.minigrid.make_minigrid` presents to the trainer:

- ``reset(seed=)`` -> ``obs [N, 7, 7, 3] uint8, info``; ``step(actions)`` -> ``obs, reward
  (float64), terminated, truncated, info``.
- Same-step autoreset. EnvPool itself resets *on the call after* a done (NEXT_STEP: that call
  ignores the action and returns reward 0 and the reset observation). Here the done envs are
  reset with ``pool.reset(env_ids)`` inside the same ``step``, so the returned obs of a done env
  is its new episode's first obs, the true last obs is in ``info["final_obs"]`` and no
  transition ever crosses an episode boundary (the next step of that env is a real step).
- ``info["agent_pos"]`` [N, 2] int64 every step (EnvPool reports it itself);
  ``info["final_obs"]`` [N, 7, 7, 3] plus ``info["_final_obs"]`` and ``info["final_info"]``
  (``agent_pos``, ``is_success`` with ``_agent_pos`` / ``_is_success`` masks) on steps where
  some env ended. Only rows where the mask is True are meaningful (the Gymnasium backend puts
  ``None`` in the others).
- ``call("layout")``, ``get_attr("state")``, ``set_attr("state", ...)``.

What was checked against Gymnasium MiniGrid 3.2 (``tests/envs/test_envpool.py``):

- Observations: EnvPool's obs is a dict ``{"image": (7, 7, 3) uint8, "direction": int,
  "mission": bytes}``. ``image`` has the same encoding (``OBJECT_TO_IDX``, ``COLOR_TO_IDX``,
  ``STATE_TO_IDX``) and the same axis order ``[view_x, view_y, (type, colour, state)]`` as
  ``ImgObsWrapper``; for any state, it equals Gymnasium's ``gen_obs()["image"]`` of the same
  grid, agent and carried object (checked step by step on 13 ids, door states and carrying
  included), and on Empty-NxN, whose layout is deterministic, whole trajectories are identical.
  Only ``image`` is returned, as ``ImgObsWrapper`` does.
- Rewards are MiniGrid's ``1 - 0.9 * step_count / max_steps`` on success, and
  ``max_episode_steps`` sets ``max_steps`` (the reward formula uses it). Default ``max_steps``
  equals Gymnasium's for every MiniGrid id (some BabyAI ids differ: mission-dependent).
- Termination: EnvPool reports ``terminated = done & ~truncated``, so an episode that ends on
  its last allowed step comes back *truncated only*. Gymnasium reports both. This wrapper
  marks such an episode terminated too when its reward is nonzero (success, or a
  Dynamic-Obstacles collision) or, in lava envs, when the agent stands on lava. A zero-reward
  failure other than lava on exactly the last step (wrong object in Fetch/GoTo*/PutNear/Memory)
  is still reported truncated only.

What differs from the Gymnasium backend, and cannot be changed from Python:

- Layouts: for the same seed, EnvPool's generators draw other layouts than Gymnasium's.
  Env ``i`` is seeded with ``seed + i`` (as ``SyncVectorEnv.reset(seed=)`` seeds), seeds are
  fixed when the pool is created (``reset(seed=s)`` therefore rebuilds the pool, which takes
  under a millisecond), and every reset of an env draws its next layout from that env's own
  RNG stream. **A fixed ``layout_seed`` does not make every episode reuse one layout** (it does
  in the Gymnasium backend): here ``layout_seed`` seeds *every* env with that one seed
  (``env_seed=[layout_seed] * N``), so all envs start on the same layout, the one
  ``layout_seed`` picks, and then all walk the same sequence of layouts, one per episode.
  Where the layout is deterministic (Empty-NxN, ...) this makes no difference;
  :func:`layout_is_fixed` tells the two apart, and a warning is raised where ``layout_seed`` is
  set for an id whose layout changes.
- ``call("layout")`` is built from EnvPool's debug state (the full grid, agent and goal) of each
  env at the last ``reset()``: ``reachable`` (BFS from the start through everything but walls
  and lava, as the Gymnasium backend does), ``start``, ``goals``, ``image`` (drawn by minigrid's
  own renderer from the decoded grid, so the same pixels as the Gymnasium backend for the same
  grid) and ``tile_size``. Where layouts change per episode it describes the first episode only.
- ``get_attr("state")`` is ``None`` per env: EnvPool cannot snapshot or restore an env.
  ``set_attr("state", [None, ...])`` does nothing (anything else raises). A resumed run
  therefore continues from freshly reset envs, not from where it stopped: not bit-exact.
- Observations: ``symbolic`` only (rgb can be painted from it by ``AtlasPixels``).
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from functools import lru_cache
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv

from explab.envs import usable_cores

LAVA = 9  # minigrid OBJECT_TO_IDX["lava"]
_LAVA_IDS = ("Lava", "DistShift")


def registered_ids() -> list[str]:
    """The MiniGrid/BabyAI ids EnvPool implements (a subset of Gymnasium MiniGrid's)."""
    import envpool

    return sorted(i for i in envpool.list_all_envs() if i.startswith(("MiniGrid-", "BabyAI-")))


def _grid(state: Any) -> np.ndarray:
    """EnvPool's debug grid as minigrid's ``Grid.encode()`` array, ``[width, height, 3]``."""
    return np.asarray(state.grid, dtype=np.uint8).reshape(state.width, state.height, 3)


@lru_cache(maxsize=256)
def layout_is_fixed(
    name: str, seed: int = 1, resets: int = 3, max_episode_steps: int | None = None
) -> bool:
    """Whether EnvPool's ``name`` draws the same grid, start cell and direction on every reset."""
    import envpool

    kwargs = {} if max_episode_steps is None else {"max_episode_steps": max_episode_steps}
    pool = envpool.make(name, env_type="gymnasium", num_envs=1, seed=seed, num_threads=1, **kwargs)
    try:
        seen = []
        for _ in range(resets):
            pool.reset()
            s = pool.debug_states()[0]
            seen.append((_grid(s).tobytes(), tuple(s.agent_pos), int(s.agent_dir)))
        return all(x == seen[0] for x in seen)
    finally:
        pool.close()


def _layout(state: Any, tile_size: int) -> dict[str, Any]:
    """The Gymnasium backend's ``layout`` dict, computed by its own code from a debug state."""
    from minigrid.core.grid import Grid

    from explab.envs.minigrid.grid_layout import grid_layout

    grid, _ = Grid.decode(_grid(state))
    return grid_layout(grid, tuple(state.agent_pos), tile_size)


class EnvpoolMiniGrid(VectorEnv):
    """EnvPool MiniGrid with same-step autoreset; see the module docstring for the contract."""

    metadata: ClassVar[dict[str, Any]] = {"autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(
        self,
        env_id: str,
        num_envs: int,
        *,
        layout_seed: int | None = 1,
        max_episode_steps: int | None = None,
        num_threads: int | None = None,
        seed: int = 0,
        warn_layout: bool = True,
    ) -> None:
        import envpool

        if env_id not in registered_ids():
            raise ValueError(f"EnvPool has no MiniGrid env '{env_id}'")
        self.env_id = env_id
        self.num_envs = int(num_envs)
        self.layout_seed = layout_seed
        self.max_episode_steps = max_episode_steps
        if num_threads is None:
            num_threads = min(self.num_envs, usable_cores())
        self.num_threads = int(num_threads)
        self._envpool = envpool
        self._check_lava = any(k in env_id for k in _LAVA_IDS)
        self._all = np.arange(self.num_envs, dtype=np.int32)
        self._all_mask = np.ones(self.num_envs, dtype=bool)
        self._pool: Any = None
        self._reset_states: list[Any] | None = None
        self._make_pool(seed)

        image = self._pool.observation_space["image"]
        self.single_observation_space = gym.spaces.Box(0, 255, image.shape, np.uint8)
        self.single_action_space = gym.spaces.Discrete(int(self._pool.action_space.n))
        batch = gym.vector.utils.batch_space
        self.observation_space = batch(self.single_observation_space, self.num_envs)
        self.action_space = batch(self.single_action_space, self.num_envs)
        self.closed = False

        # Whether every episode gets the same layout (True for deterministic ones like Empty-NxN).
        probe_seed = 1 if layout_seed is None else layout_seed
        self.fixed_layout = layout_is_fixed(env_id, probe_seed, max_episode_steps=max_episode_steps)
        if warn_layout and layout_seed is not None and not self.fixed_layout:
            warnings.warn(
                f"minigrid.backend=envpool: '{env_id}' draws a new layout every episode; "
                f"minigrid.layout_seed={layout_seed} only fixes the first one (all envs share one "
                "sequence of layouts). "
                "The gymnasium backend keeps one layout for the whole run.",
                stacklevel=2,
            )

    # ------------------------------------------------------------------------ pool
    def _make_pool(self, seed: int) -> None:
        if self._pool is not None:
            self._pool.close()
        kwargs: dict[str, Any] = {}
        if self.max_episode_steps is not None:
            kwargs["max_episode_steps"] = int(self.max_episode_steps)
        if self.layout_seed is not None:
            kwargs["env_seed"] = [int(self.layout_seed)] * self.num_envs
        self._seed = int(seed)
        self._pool = self._envpool.make(
            self.env_id,
            env_type="gymnasium",
            num_envs=self.num_envs,
            seed=self._seed,
            num_threads=self.num_threads,
            **kwargs,
        )

    def _reset_ids(self, ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Reset the envs ``ids`` (sorted int32) now; their first obs and agent cells."""
        pool = self._pool
        if hasattr(pool, "_reset"):
            # What pool.reset(ids) does, minus its two rebuilds of the config dict (~30 us).
            pool._reset(ids)
            obs, info = pool.recv(reset=True, return_info=True)
        else:  # pragma: no cover - other envpool versions
            obs, info = pool.reset(ids)
        image, pos = obs["image"], info["agent_pos"]
        got = info["env_id"]
        if got.shape != ids.shape or (got != ids).any():
            order = np.argsort(got)
            image, pos = image[order], pos[order]
        return image, pos

    # ------------------------------------------------------------------- vector API
    def reset(
        self, *, seed: int | list[int] | None = None, options: dict | None = None
    ) -> tuple[np.ndarray, dict]:
        """Reset every env. ``seed=s`` rebuilds the pool so env ``i`` is seeded ``s + i``
        (ignored where ``layout_seed`` is set: then every env gets ``layout_seed``)."""
        if options:
            raise ValueError(f"EnvpoolMiniGrid.reset takes no options, got {sorted(options)}")
        if seed is not None:
            if not isinstance(seed, (int, np.integer)):
                raise ValueError("EnvpoolMiniGrid.reset(seed=) takes one int (env i gets seed + i)")
            self._make_pool(int(seed))
        image, pos = self._reset_ids(self._all)
        self._reset_states = list(self._pool.debug_states(self._all))
        return image, {"agent_pos": pos.astype(np.int64), "_agent_pos": self._all_mask.copy()}

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
        obs, reward, term, trunc, info = self._pool.step(np.asarray(actions))
        image, pos = obs["image"], info["agent_pos"]
        got = info["env_id"]
        if got.shape != self._all.shape or (got != self._all).any():  # sync mode keeps order
            order = np.argsort(got)
            image, pos = image[order], pos[order]
            reward, term, trunc = reward[order], term[order], trunc[order]
        reward = reward.astype(np.float64)
        term = np.array(term, dtype=bool)
        trunc = np.array(trunc, dtype=bool)
        pos = pos.astype(np.int64)

        # EnvPool's terminated is done & ~truncated: an episode that ends on its last allowed
        # step comes back truncated only. Gymnasium MiniGrid reports it terminated as well.
        cut = trunc & ~term
        if cut.any():
            term |= cut & (reward != 0)  # MiniGrid pays nonzero rewards only on termination
            if self._check_lava:
                ids = np.flatnonzero(cut & (reward == 0)).astype(np.int32)
                if len(ids):
                    for i, s in zip(ids, self._pool.debug_states(ids)):
                        x, y = s.agent_pos
                        term[i] |= bool(_grid(s)[x, y, 0] == LAVA)

        done = term | trunc
        out_info: dict[str, Any] = {"agent_pos": pos, "_agent_pos": self._all_mask.copy()}
        if done.any():
            ids = np.flatnonzero(done).astype(np.int32)
            new_image, new_pos = self._reset_ids(ids)
            final_obs = image
            image = image.copy()
            image[ids] = new_image
            final_pos = pos.copy()
            pos[ids] = new_pos
            out_info["final_obs"] = final_obs
            out_info["_final_obs"] = done
            out_info["final_info"] = {
                "agent_pos": final_pos,
                "_agent_pos": done,
                "is_success": term & (reward > 0),
                "_is_success": done,
            }
            out_info["_final_info"] = done
        return image, reward, term, trunc, out_info

    def call(self, name: str, *args: Any, **kwargs: Any) -> tuple[Any, ...]:
        if name == "layout":
            if self._reset_states is None:
                raise RuntimeError("call('layout') needs a reset() first")
            tile_size = kwargs.pop("tile_size", args[0] if args else 16)
            return tuple(_layout(s, tile_size) for s in self._reset_states)
        raise AttributeError(f"EnvpoolMiniGrid supports call('layout') only, not call({name!r})")

    def get_attr(self, name: str) -> tuple[Any, ...]:
        n = self.num_envs
        if name == "state":
            return (None,) * n
        if name == "layout_seed":
            return (self.layout_seed,) * n
        if name == "max_steps":
            return tuple(int(s.max_steps) for s in self._pool.debug_states(self._all))
        if name == "agent_view_size":
            return (int(self.single_observation_space.shape[0]),) * n
        if name == "see_through_walls":
            return (False,) * n
        raise AttributeError(f"EnvpoolMiniGrid has no per-env attribute {name!r}")

    def set_attr(self, name: str, values: Any) -> None:
        if name == "state":
            many = isinstance(values, Sequence) and not isinstance(values, (str, bytes))
            vals = list(values) if many else [values]
            if all(v is None for v in vals):
                return  # EnvPool cannot restore env states: a resumed run starts from fresh resets
            raise ValueError(
                "minigrid.backend=envpool cannot restore saved env states (this checkpoint holds states "
                "of the gymnasium backend); resume it with minigrid.backend=gymnasium"
            )
        raise AttributeError(f"EnvpoolMiniGrid cannot set {name!r}")

    def close(self, **kwargs: Any) -> None:
        if self._pool is not None:
            self._pool.close()
            self._pool = None
        self.closed = True

    def __repr__(self) -> str:
        return (
            f"EnvpoolMiniGrid({self.env_id!r}, num_envs={self.num_envs}, "
            f"layout_seed={self.layout_seed})"
        )
