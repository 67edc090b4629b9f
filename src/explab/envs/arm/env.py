"""``arm:``: the arm report's robot-arm tasks, a 7-DOF WAM-like arm (``model``) in MuJoCo.

The report drove a Barrett WAM in the SL simulator by commanding joint accelerations, which
SL's inverse-dynamics controller realises. We do the same without the dynamics: each step
integrates the commanded accelerations kinematically (semi-implicit Euler, dt = 0.01 s) and
MuJoCo is used only for kinematics, collision detection and rendering. That is exact, cheap
(no contact forces to solve) and what a well-tuned tracking controller would give.

Ids (``arm:<id>``), 500 steps an episode unless ``env.max_episode_steps`` says otherwise:

* ``Reach``: one ball; the report's dense reward ``-(15·d + 0.3·v + 0.001·‖a‖)`` (d: the
  end-effector's distance to the ball, v: its Cartesian speed, a: the applied joint
  accelerations); the episode terminates, a success, once d < the goal range.
* ``MultiBall``: three balls worth 25, 10 and 5 a step (``arm.ball_rewards``), the best the
  farthest from the start; the reward is sparse (a ball's worth while the end-effector is in
  its range, else 0) and nothing terminates. Success: ball 0 was reached.
* ``MultiBallObstacles``: the same balls behind three obstacles; every step in which any
  link touches one adds ``arm.collision_penalty``.

Observation (float32): joint angles [0:7], joint velocities [7:14], end-effector position
[14:17] (x, y at 14, 15) and velocity [17:20] (its displacement over the last step / dt,
which with the semi-implicit integration is exactly what the joints did), then each ball's
position and each obstacle's centre (3 each). ``info["ee_pos"]`` every step; at an episode's end ``is_success`` and the
per-episode ``ep_reached``, ``ep_ball_<k>`` and ``ep_collisions``.
"""

from __future__ import annotations

import math
import os
import pickle
import sys
from dataclasses import dataclass
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

from explab.envs.arm.model import LINKS, arm_xml
from explab.errors import CheckpointError, ConfigError, ExplabError

DT = 0.01  # s per step
ACTION_BOUND = 20.0  # rad/s² (the report's Table 1)
EPISODE_STEPS = 500  # the report's maximal steps per episode
#: The start pose: shoulder tilted forward, elbow bent, wrist pitched, so that no two joint
#: axes line up (all zeros, straight up, is singular). The end-effector starts at about
#: (0.468, 0, 0.643) m, in front of the base.
HOME = np.array([0.0, 0.3, 0.0, 1.8, 0.0, 0.5, 0.0])
#: the dense reward's weights on distance, speed and acceleration (report §3.1)
REACH_WEIGHTS = (15.0, 0.3, 0.001)
OBS_EE = 14  # the end-effector's x, y, z in the observation; x-y is the probe's plane
WORKSPACE = 1.0  # the probe's half-width (m); the arm reaches about 0.94 m from its axis
REACH_RADIUS = 0.94  # UPPER_ARM + FOREARM + HAND

#: a state is a dict of numpy arrays and ints (the suite's ``state_modules``)
STATE_MODULES: tuple[str, ...] = ("numpy",)

_BALLS_MULTI = ((-0.30, -0.55, 0.45), (0.20, 0.55, 0.55), (0.55, -0.30, 0.35))


@dataclass(frozen=True)
class Task:
    """One scene: balls (best first), obstacles (``arm_model.arm_xml``'s dicts), reward kind."""

    balls: tuple[tuple[float, float, float], ...]
    obstacles: tuple[dict[str, Any], ...] = ()
    dense: bool = False


TASKS: dict[str, Task] = {
    "Reach": Task(balls=((0.35, 0.45, 0.35),), dense=True),
    "MultiBall": Task(balls=_BALLS_MULTI),
    "MultiBallObstacles": Task(balls=_BALLS_MULTI, obstacles=(
        # a pillar on the table, in the way of the end-effector's straight line to ball 0
        {"type": "capsule", "pos": (0.12, -0.25, 0.3), "size": (0.05, 0.3)},
        # a sphere on the straight line from the start to ball 1
        {"type": "sphere", "pos": (0.33, 0.28, 0.6), "size": (0.08,)},
        # a panel in front of ball 0, across the same line
        {"type": "box", "pos": (-0.1, -0.4, 0.5), "size": (0.12, 0.02, 0.12)},
    )),
}


#: what gives the arm its MuJoCo (pyproject.toml's ``mujoco`` extra)
INSTALL = "pip install 'explab[mujoco]'"


def _mujoco() -> Any:
    """MuJoCo, imported on first use (``import explab`` works without it), headless by
    default; one line with the install command where it is missing."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    try:
        import mujoco
    except ImportError:
        raise ConfigError(
            f"config key 'env.id': the arm: suite needs the mujoco package, which is not installed. "
            f"Install it with `{INSTALL}`"
        ) from None
    return mujoco


def _check_headless_gl() -> None:
    """A clear error instead of GLFW aborting the process: MuJoCo picks its GL backend when
    first imported, so one imported before explab set ``MUJOCO_GL=egl`` wants a display."""
    try:
        from mujoco.rendering.classic import gl_context
    except ImportError:  # another MuJoCo layout: let the Renderer speak for itself
        return
    backend = getattr(gl_context, "_MUJOCO_GL", "egl")
    if sys.platform.startswith("linux") and backend in ("", "glfw", "enable", "enabled", "on", "true", "1") \
            and not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
        raise ExplabError("rendering the arm: MuJoCo was imported with MUJOCO_GL unset (GLFW) and there is "
                          "no display. Set MUJOCO_GL=egl (or osmesa) before starting Python")


class ArmEnv(gym.Env):
    """One arm task, stepped kinematically by joint accelerations (see the module docstring).

    ``state`` (pickled plain numpy data) saves the joints and the episode's bookkeeping for an
    exact resume; the MuJoCo model is rebuilt, not pickled."""

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": round(1 / DT)}

    def __init__(self, task: str = "Reach", goal_range: float = 0.05, velocity_limit: float = 3.0,
                 collision_penalty: float = -10.0, ball_rewards: tuple[float, ...] = (25.0, 10.0, 5.0),
                 max_episode_steps: int | None = None, render_mode: str | None = None,
                 render_size: tuple[int, int] = (360, 480)) -> None:
        if task not in TASKS:
            raise ValueError(f"unknown arm task {task!r}; tasks: {', '.join(TASKS)}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode {render_mode!r}: the arm renders rgb_array only")
        self._kwargs = {"task": task, "goal_range": goal_range, "velocity_limit": velocity_limit,
                        "collision_penalty": collision_penalty, "ball_rewards": tuple(ball_rewards),
                        "max_episode_steps": max_episode_steps, "render_mode": render_mode,
                        "render_size": tuple(render_size)}
        spec = TASKS[task]
        self.task = task
        self.dense = spec.dense
        self.balls = np.asarray(spec.balls, dtype=np.float64)
        self.ball_rewards = np.asarray(ball_rewards, dtype=np.float64)[: len(self.balls)]
        self.goal_range = float(goal_range)
        self.velocity_limit = float(velocity_limit)
        self.collision_penalty = float(collision_penalty)
        self.max_episode_steps = int(max_episode_steps or EPISODE_STEPS)
        self.render_mode = render_mode
        self.render_size = (int(render_size[0]), int(render_size[1]))  # height, width

        mj = self._mj = _mujoco()
        height, width = self.render_size
        self.model = mj.MjModel.from_xml_string(
            arm_xml(self.balls, list(spec.obstacles), offscreen=(max(640, width), max(480, height))))
        self.data = mj.MjData(self.model)
        m = self.model
        self._qpos, self._qvel = self.data.qpos, self.data.qvel  # views into MjData
        self._lo, self._hi = m.jnt_range[:, 0].copy(), m.jnt_range[:, 1].copy()
        self._ee = self.data.site_xpos[m.site("ee").id]  # a view, current after mj_kinematics
        self.obstacle_geoms = np.array([m.geom(f"obstacle{i}").id for i in range(len(spec.obstacles))], dtype=np.int64)
        self.link_bodies = np.array([m.body(name).id for name in LINKS], dtype=np.int64)
        self._has_obstacles = len(self.obstacle_geoms) > 0
        self._renderer: Any = None

        mj.mj_kinematics(m, self.data)
        #: the scene's part of every observation: ball positions, then obstacle centres
        self._scene = np.concatenate([self.balls.ravel(), self.data.geom_xpos[self.obstacle_geoms].ravel()])
        self._ball_list = [(*map(float, b), float(r)) for b, r in
                           zip(self.balls, np.resize(self.ball_rewards, len(self.balls)))]
        self._a = np.zeros(7)  # the applied (clipped) acceleration of the last step
        self._held = np.zeros(7)
        n_obs = 20 + len(self._scene)
        low = np.full(n_obs, -np.inf, dtype=np.float32)
        high = np.full(n_obs, np.inf, dtype=np.float32)
        low[:7], high[:7] = self._lo, self._hi
        low[7:14], high[7:14] = -self.velocity_limit, self.velocity_limit
        self.observation_space = gym.spaces.Box(low, high, dtype=np.float32)
        self.action_space = gym.spaces.Box(-ACTION_BOUND, ACTION_BOUND, (7,), dtype=np.float32)
        self._start()

    # ------------------------------------------------------------------ dynamics
    def _start(self) -> None:
        self._qpos[:] = HOME
        self._qvel[:] = 0.0
        self._t = 0
        self._reached = np.zeros(len(self.balls), dtype=bool)
        self._collisions = 0
        self._ee_vel = np.zeros(3)
        self._forward()

    def _forward(self) -> None:
        """Site positions (and, with obstacles, contacts) for the current joints."""
        self._mj.mj_kinematics(self.model, self.data)
        if self._has_obstacles:
            self._mj.mj_collision(self.model, self.data)
        self._ee_prev = self._ee.copy()

    def _observation(self) -> np.ndarray:
        return np.concatenate((self._qpos, self._qvel, self._ee, self._ee_vel, self._scene), dtype=np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        """The fixed start pose (no randomness: the scene is the same every episode)."""
        super().reset(seed=seed)
        self._start()
        return self._observation(), {"ee_pos": self._ee.copy()}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        # Plain ufuncs into preallocated buffers: np.clip's Python wrapper costs more than
        # the arithmetic on seven numbers.
        a, held, q, qd = self._a, self._held, self._qpos, self._qvel
        np.minimum(np.maximum(np.asarray(action, dtype=np.float64).reshape(7), -ACTION_BOUND, out=a),
                   ACTION_BOUND, out=a)
        vl = self.velocity_limit
        qd += a * DT
        np.minimum(np.maximum(qd, -vl, out=qd), vl, out=qd)
        q += qd * DT
        np.minimum(np.maximum(q, self._lo, out=held), self._hi, out=held)
        if not (held == q).all():  # a joint at its limit stops there
            qd[held != q] = 0.0
            q[:] = held
        px, py, pz = self._ee_prev
        self._forward()
        ex, ey, ez = ee = self._ee_prev  # the copy _forward just took
        vx, vy, vz = (ex - px) / DT, (ey - py) / DT, (ez - pz) / DT
        self._ee_vel = np.array((vx, vy, vz))
        self._t += 1

        r2 = self.goal_range * self.goal_range
        reward = 0.0
        best = -1
        for k, (bx, by, bz, worth) in enumerate(self._ball_list):
            if (ex - bx) ** 2 + (ey - by) ** 2 + (ez - bz) ** 2 < r2:
                self._reached[k] = True
                if best < 0:
                    best = k  # balls are best first: the best one in range pays
        terminated = False
        if self.dense:
            bx, by, bz, _ = self._ball_list[0]
            d = math.sqrt((ex - bx) ** 2 + (ey - by) ** 2 + (ez - bz) ** 2)
            wd, wv, wa = REACH_WEIGHTS
            reward = -(wd * d + wv * math.sqrt(vx * vx + vy * vy + vz * vz) + wa * math.sqrt(float(a @ a)))
            terminated = best == 0
        elif best >= 0:
            reward = self._ball_list[best][3]
        if self._has_obstacles and self.data.ncon > 0:
            reward += self.collision_penalty
            self._collisions += 1
        truncated = not terminated and self._t >= self.max_episode_steps
        info: dict[str, Any] = {"ee_pos": ee.copy()}
        if terminated or truncated:
            info.update(self.episode_info())
        return self._observation(), float(reward), terminated, truncated, info

    def episode_info(self) -> dict[str, Any]:
        """The episode-end numbers: success (ball 0 reached) and the ``ep_*`` averages."""
        out: dict[str, Any] = {"is_success": bool(self._reached[0]),
                               "ep_reached": float(self._reached.any()),
                               "ep_collisions": float(self._collisions)}
        for k, hit in enumerate(self._reached):
            out[f"ep_ball_{k}"] = float(hit)
        return out

    # ------------------------------------------------------------------ inspection
    @property
    def ee_pos(self) -> np.ndarray:
        return self._ee.copy()

    def colliding_links(self) -> list[int]:
        """Indices (0 = link1) of the links touching an obstacle now, from MuJoCo's contacts."""
        if not self._has_obstacles:
            return []
        n = self.data.ncon
        geoms = np.concatenate([self.data.contact.geom1[:n], self.data.contact.geom2[:n]])
        bodies = self.model.geom_bodyid[geoms]
        return [i for i, b in enumerate(self.link_bodies) if b in bodies]

    def place_obstacle(self, i: int, pos: Any) -> None:
        """Move obstacle ``i`` (its observation entry too): tests put one onto each link."""
        body = self.model.geom_bodyid[self.obstacle_geoms[i]]
        self.data.mocap_pos[self.model.body_mocapid[body]] = pos
        self._forward()
        start = 3 * len(self.balls) + 3 * i
        self._scene[start:start + 3] = self.data.geom_xpos[self.obstacle_geoms[i]]

    def set_joints(self, qpos: Any, qvel: Any = None) -> None:
        """Put the arm at ``qpos`` (clipped to the limits) for tests and demonstrations."""
        self._qpos[:] = np.clip(np.asarray(qpos, dtype=np.float64), self._lo, self._hi)
        self._qvel[:] = 0.0 if qvel is None else qvel
        self._forward()

    # ------------------------------------------------------------------ exact resume
    @property
    def state(self) -> bytes:
        return pickle.dumps({
            "qpos": self._qpos.copy(), "qvel": self._qvel.copy(), "ee_vel": self._ee_vel.copy(),
            "t": int(self._t), "reached": self._reached.copy(), "collisions": int(self._collisions),
        })

    @state.setter
    def state(self, blob: bytes) -> None:
        from explab.core.safe_pickle import safe_loads

        s = safe_loads(blob, STATE_MODULES)
        try:
            qpos, qvel = np.asarray(s["qpos"], np.float64), np.asarray(s["qvel"], np.float64)
            reached = np.asarray(s["reached"], bool)
            if qpos.shape != (7,) or qvel.shape != (7,) or reached.shape != self._reached.shape:
                raise ValueError("shapes")
            t, collisions, ee_vel = int(s["t"]), int(s["collisions"]), np.asarray(s["ee_vel"], np.float64)
        except (KeyError, TypeError, ValueError) as err:
            raise CheckpointError(f"a saved arm:{self.task} state does not fit this env ({err})") from None
        self._qpos[:], self._qvel[:] = qpos, qvel
        self._t, self._reached, self._collisions, self._ee_vel = t, reached.copy(), collisions, ee_vel.copy()
        self._forward()

    def __getstate__(self) -> dict[str, Any]:
        return {"kwargs": self._kwargs, "state": self.state}

    def __setstate__(self, saved: dict[str, Any]) -> None:
        self.__init__(**saved["kwargs"])
        self.state = saved["state"]

    # ------------------------------------------------------------------ rendering
    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        mj = self._mj
        if self._renderer is None:
            _check_headless_gl()
            self._renderer = mj.Renderer(self.model, *self.render_size)
        mj.mj_forward(self.model, self.data)  # the camera and light too, which kinematics skips
        self._renderer.update_scene(self.data, camera="view")
        return np.asarray(self._renderer.render(), dtype=np.uint8)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
