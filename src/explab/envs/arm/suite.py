"""The ``arm:`` suite, its ``arm.`` section and its probe (the end-effector seen from above)."""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from functools import partial
from typing import Any

import gymnasium as gym
import numpy as np

from explab.envs.arm.env import (
    _BALLS_MULTI,
    INSTALL,
    OBS_EE,
    REACH_RADIUS,
    STATE_MODULES,
    TASKS,
    WORKSPACE,
    ArmEnv,
    Task,
    _mujoco,
)
from explab.envs.probe import BinnedProbe, Probe
from explab.envs.suite import Suite, split_env_id
from explab.envs.vector import vectorize
from explab.errors import ConfigError
from explab.registry import SUITES


@dataclass
class ArmConfig:
    """The ``arm.`` section."""

    # Distance (m) from a ball's centre within which the end-effector has reached it.
    goal_range: float = 0.05
    # Multiplies goal_range on every task; the report's multi-ball runs (§3.3) use a 6x wider
    # range: arm.goal_range_scale=6.
    goal_range_scale: float = 1.0
    # Joint speed limit (rad/s) of the kinematic integration.
    velocity_limit: float = 3.0
    # Reward added for each step in which any link touches an obstacle (<= 0).
    collision_penalty: float = -10.0
    # Reward per step within range of each multi-ball ball, best (and farthest) first.
    ball_rewards: list[float] = field(default_factory=lambda: [25.0, 10.0, 5.0])
    # Bins along x and y of the end-effector's top-down exploration map.
    probe_bins: int = 40
    # Width of render() frames in pixels (explab render).
    render_width: int = 480
    # Height of render() frames in pixels.
    render_height: int = 360

    def check(self, cfg: Any) -> None:
        for key in ("goal_range", "goal_range_scale", "velocity_limit"):
            value = getattr(self, key)
            if not (math.isfinite(value) and value > 0):
                raise ConfigError(f"config key 'arm.{key}' must be a positive number, got {value}")
        if not (math.isfinite(self.collision_penalty) and self.collision_penalty <= 0):
            raise ConfigError(f"config key 'arm.collision_penalty' is a penalty: it must be <= 0, "
                              f"got {self.collision_penalty}")
        n = len(_BALLS_MULTI)
        r = list(self.ball_rewards)
        if len(r) != n or not all(math.isfinite(x) and x > 0 for x in r) or any(a <= b for a, b in itertools.pairwise(r)):
            raise ConfigError(f"config key 'arm.ball_rewards' must be {n} positive rewards, best first "
                              f"(strictly decreasing: ball 0 is the best and farthest), got {r}")
        for key in ("probe_bins", "render_width", "render_height"):
            if getattr(self, key) <= 0:
                raise ConfigError(f"config key 'arm.{key}' must be positive, got {getattr(self, key)}")



class ArmProbe(BinnedProbe):
    """The end-effector's x-y position seen from above; the map is drawn over a plan of the
    obstacles' footprints and the arm's reach, with the start and the balls marked."""

    def __init__(self, task: Task, bins: int) -> None:
        super().__init__(dims=(OBS_EE, OBS_EE + 1), low=(-WORKSPACE, -WORKSPACE), high=(WORKSPACE, WORKSPACE),
                         labels=("end-effector x (m)", "end-effector y (m)"), bins=bins)
        centres = -WORKSPACE + (np.arange(bins) + 0.5) * (2 * WORKSPACE / bins)
        self.reachable = np.hypot(centres[:, None], centres[None, :]) <= REACH_RADIUS  # [x, y]
        self.task = task

    def plan(self, size: int = 200) -> np.ndarray:
        """[size, size] uint8, top row at y = +WORKSPACE: reach disc light, obstacles dark."""
        y, x = np.meshgrid(np.linspace(WORKSPACE, -WORKSPACE, size), np.linspace(-WORKSPACE, WORKSPACE, size),
                           indexing="ij")
        img = np.where(np.hypot(x, y) <= REACH_RADIUS, 235, 190).astype(np.uint8)
        for o in self.task.obstacles:
            (px, py, _), s = o["pos"], o["size"]
            inside = ((np.abs(x - px) <= s[0]) & (np.abs(y - py) <= s[1]) if o["type"] == "box"
                      else np.hypot(x - px, y - py) <= s[0])
            img[inside] = 90
        return img

    def background(self) -> dict[str, Any]:
        start = start_ee()
        return {**super().background(), "plan": self.plan(),
                "spawns": start[None, :2], "goals": np.asarray(self.task.balls)[:, :2]}


def start_ee() -> np.ndarray:
    """The end-effector's position in the start pose, from MuJoCo's kinematics."""
    env = ArmEnv("Reach")
    try:
        return env.ee_pos
    finally:
        env.close()


@SUITES.register()
class ArmSuite(Suite):
    name = "arm"
    config_class = ArmConfig
    description = f"The arm report's 7-DOF arm reaching balls by joint accelerations (MuJoCo kinematics); `{INSTALL}`"
    state_modules = STATE_MODULES  # a state is a dict of numpy arrays and ints

    def ids(self, cfg: Any = None) -> list[str]:
        return list(TASKS)

    def check(self, cfg: Any) -> None:
        _mujoco()
        super().check(cfg)

    def snapshot(self, cfg: Any) -> bool:
        return True

    def _factory(self, cfg: Any, render_mode: str | None = None) -> partial:
        a = cfg.arm
        return partial(ArmEnv, split_env_id(cfg.env.id)[1], goal_range=a.goal_range * a.goal_range_scale,
                       velocity_limit=a.velocity_limit, collision_penalty=a.collision_penalty,
                       ball_rewards=tuple(a.ball_rewards), max_episode_steps=cfg.env.max_episode_steps,
                       render_mode=render_mode, render_size=(a.render_height, a.render_width))

    def make_vector_env(self, cfg: Any, num_envs: int, mode: str | None = None) -> gym.vector.VectorEnv:
        return vectorize([self._factory(cfg)] * num_envs, mode or cfg.env.vectorization, cfg.env.num_workers)

    def make_env(self, cfg: Any, render_mode: str | None = None) -> gym.Env:
        return self._factory(cfg, render_mode)()

    def probe(self, cfg: Any, envs: gym.vector.VectorEnv) -> Probe | None:
        return ArmProbe(TASKS[split_env_id(cfg.env.id)[1]], cfg.arm.probe_bins)
