"""The ``lab3d:`` suite and its ``lab3d.`` section (the ``vizdoom.`` keys, with each task's time
limit, the layout, the actions and the frames), and its exploration probe."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from typing import Any, Literal

import gymnasium as gym
import numpy as np

from explab.config.checks import check_range
from explab.envs.doom.engine import INSTALL, require_vizdoom
from explab.envs.doom.suite import VizDoomConfig, VizDoomSuite
from explab.envs.lab3d import maps as M
from explab.envs.lab3d.env import TASKS, Lab3DEnv, require_labmaze, stairway, task_spec
from explab.envs.probe import PositionProbe, Probe
from explab.envs.suite import split_env_id
from explab.errors import ConfigError
from explab.registry import SUITES

# -------------------------------------------------------------------------- the probe


def plan_picture(cells: np.ndarray, heights: np.ndarray | None = None, px: int = 4) -> np.ndarray:
    """An RGB floor plan (rows from the top, ``px`` pixels a cell): dark solid cells, a
    light floor, darker as it rises (``heights``, per sector)."""
    shade = np.full(cells.shape, 228.0)
    if heights is not None:
        top = max(float(np.max(heights)), 1.0)
        shade = np.where(cells >= 0, 228.0 - 90.0 * np.asarray(heights)[np.maximum(cells, 0)] / top, 0)
    shade = np.where(cells >= 0, shade, 40.0).astype(np.uint8)
    img = np.repeat(np.repeat(shade, px, axis=0), px, axis=1)
    return np.ascontiguousarray(np.repeat(img[..., None], 3, axis=2).transpose(1, 0, 2)[::-1])


def make_probe(task: str, cell: float, layout: str = "dmlab", fruit: str = "all") -> PositionProbe:
    """Stairway: its floor, with the start and the melon marked. Explore: the maze's square
    (its frame solid, every cell inside one a maze may open), since each episode has its own."""
    spec = task_spec(task, layout)
    low = (0.0, 0.0)
    if spec.maze is None:
        lay = stairway(layout, fruit)
        low, unit = lay.grid.origin, lay.grid.unit
        cells = lay.grid.cells
        heights = np.asarray([s.floor for s in lay.grid.sectors], dtype=np.float64)
        extra = {"plan": plan_picture(cells, heights), "spawns": lay.spawns,
                 "goals": np.asarray([[t.x, t.y] for t in lay.grid.things if t.type == M.MELON])}
    else:
        n = spec.maze[0]
        cells = np.full((n, n), -1, dtype=np.int64)
        cells[1:-1, 1:-1] = 0
        extra = {"plan": plan_picture(cells)}
        unit = M.MAZE_UNIT_V1 if layout == "v1" else M.MAZE_UNIT
    width, height = cells.shape[0] * unit, cells.shape[1] * unit
    shape = (int(np.ceil(width / cell)), int(np.ceil(height / cell)))
    # a probe cell is reachable when any floor cell overlaps it (sampled a map cell apart)
    sub = max(1, int(np.ceil(cell / unit)))
    offsets = (np.arange(sub) + 0.5) * cell / sub
    def index(n: int, size: int) -> np.ndarray:  # [n, sub] map cells under each probe cell
        return ((np.arange(n)[:, None] * cell + offsets[None]) / unit).astype(int).clip(0, size - 1)
    ix, iy = index(shape[0], cells.shape[0]), index(shape[1], cells.shape[1])
    reachable = (cells[ix[:, :, None, None], iy[None, None, :, :]] >= 0).any(axis=(1, 3))
    return PositionProbe(low=low, cell=float(cell), shape=shape, reachable=reachable, extra=extra)


# ------------------------------------------------------------------------------ the suite


@dataclass
class Lab3DConfig(VizDoomConfig):
    """The ``lab3d.`` section: the ``vizdoom.`` keys, with each task's time limit, the
    layout, the actions and the frames."""

    # Frames: gray42 (42 x 42 gray) or rgb84 (84 x 84 RGB, the paper's), both area-filtered
    # from the render. The default stays gray42 until issue 44's ablation decides.
    obs: Literal["gray42", "rgb84"] = "gray42"
    # The frames' side; unset: the obs's own (42, 84).
    obs_size: int | None = None  # type: ignore[assignment]
    # dmlab: EC's DEFAULT_ACTION_SET, 9 actions (fire a no-op) at DeepMind Lab's speed and
    # turn rate; turn4: no-op, forward, look left, look right at those rates; doom4: those four
    # with ViZDoom's own buttons (faster), as the archived runs played.
    action_set: Literal["dmlab", "turn4", "doom4"] = "dmlab"
    # dmlab: the levels as DeepMind Lab builds them; v1: explab's first drawings (the archived
    # runs': a U corridor and a straight stair, 128-unit maze cells, the large maze 2,025 steps).
    layout: Literal["dmlab", "v1"] = "dmlab"
    # Stairway to Melon's fruit: all (the level); lemon_melon (no apples) and melon (no
    # apples, no lemon), the rungs of issue 44's ladder. Explore Goal Locations takes all only.
    fruit: Literal["all", "lemon_melon", "melon"] = "all"

    # Game time per episode; unset: the task's, 4 tics an agent step (Explore Goal Locations
    # 5,400 tics, i.e. 1,350 agent steps at frame_skip 4; its large maze 7,200: 1,800 (v1:
    # 8,100); Stairway to Melon 2,100: 525). env.max_episode_steps, when set, gives the limit
    # in agent steps.
    episode_tics: int | None = None  # type: ignore[assignment]
    # Map units per cell of the exploration maps; unset: half a maze cell on the mazes (50;
    # v1: 64), 32 on the stairway (the player is 32 wide).
    probe_cell: int | None = None  # type: ignore[assignment]
    # Mazes written into each engine start (one per episode); then the engine restarts with
    # new ones (about 0.25 s). Explore Goal Locations only.
    mazes_per_engine: int = 64

    def check(self, cfg: Any) -> None:
        check_range({f"lab3d.{k}": getattr(self, k) for k in
                     ("frame_skip", "obs_size", "frame_stack", "episode_tics", "mazes_per_engine")},
                    1)
        check_range({"lab3d.probe_cell": self.probe_cell}, 8, hint=" (map units; e.g. 64)")
        if self.fruit != "all" and TASKS[split_env_id(cfg.env.id)[1]].maze is not None:
            raise ConfigError(f"config key 'lab3d.fruit': '{self.fruit}' takes fruit off Stairway "
                              f"to Melon, which {cfg.env.id} has none of; leave lab3d.fruit=all")
        height = int(self.resolution.split("x")[1])
        check_range({"lab3d.obs_size": self.obs_size}, 16, height,
                    hint=" (16: the pixel encoders' smallest input; the top: the render's height, "
                         "lab3d.resolution)")

    def steps(self, cfg: Any, task: str) -> int:
        if cfg.env.max_episode_steps is not None:
            return int(cfg.env.max_episode_steps)
        tics = task_spec(task, self.layout).steps * 4 if self.episode_tics is None else int(self.episode_tics)
        return -(-tics // self.frame_skip)


@SUITES.register()
class Lab3DSuite(VizDoomSuite):
    """DeepMind Lab's Explore Goal Locations and Stairway to Melon on ViZDoom: pixels, no
    snapshot and ``make_env`` as MyWayHome's."""

    name = "lab3d"
    config_class = Lab3DConfig
    description = ("DeepMind Lab's Explore Goal Locations (labmaze mazes) and Stairway to Melon, "
                   f"rebuilt as ViZDoom maps, DeepMind Lab's 9 actions, 42x42 gray or 84x84 RGB; `{INSTALL}`")

    def ids(self, cfg: Any = None) -> list[str]:
        return list(TASKS)

    def check(self, cfg: Any) -> None:
        require_vizdoom()
        require_labmaze()
        super().check(cfg)

    def _factory(self, cfg: Any, render_mode: str | None = None,
                 core: int | None = None) -> Callable[[], gym.Env]:
        require_vizdoom()
        lab, task = cfg.lab3d, split_env_id(cfg.env.id)[1]
        return partial(Lab3DEnv, task, frame_skip=lab.frame_skip, obs_size=lab.obs_size,
                       frame_stack=lab.frame_stack, max_episode_steps=lab.steps(cfg, task),
                       resolution=lab.resolution, render_mode=render_mode, core=core,
                       mazes_per_engine=lab.mazes_per_engine, action_set=lab.action_set,
                       obs=lab.obs, layout=lab.layout, fruit=lab.fruit)

    def probe(self, cfg: Any, envs: gym.vector.VectorEnv) -> Probe | None:
        task = split_env_id(cfg.env.id)[1]
        cell, layout = cfg.lab3d.probe_cell, cfg.lab3d.layout
        if cell is None:
            cell = M.STAIR_UNIT if TASKS[task].maze is None else (
                M.MAZE_UNIT_V1 if layout == "v1" else M.MAZE_UNIT) / 2
        return make_probe(task, cell, layout, cfg.lab3d.fruit)
