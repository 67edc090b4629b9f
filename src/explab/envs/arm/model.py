"""The MJCF of the ``arm:`` suite's robot: a 7-DOF arm with a Barrett WAM's layout and limits.

The arm report ran a Barrett WAM in the SL simulator; we stand in with a model of our
own. It keeps what the tasks depend on: a shoulder of three joints (z, y, z) at one point
0.346 m above the table, a 0.55 m upper arm, an elbow (y), a 0.30 m forearm, a wrist of three
joints (z, y, z) at one point and a hand to the end-effector site, with the WAM's joint
ranges. It drops the WAM's 4.5 cm elbow offsets, so that forward kinematics is a plain chain
of rotations about z and y and the straight-up pose (all zeros) is a known singularity.

Each moving link has one capsule (the shoulder and wrist yokes are short capsules across the
axes), so a contact names the link that made it. Collisions: arm geoms have
``contype=1 conaffinity=0``, obstacles ``contype=0 conaffinity=1`` and everything else
(floor, balls) neither, so MuJoCo reports arm-obstacle pairs only: no link-link and no
link-floor contacts.
"""

from __future__ import annotations

import numpy as np

BASE_HEIGHT = 0.346  # the shoulder point above the table (m)
UPPER_ARM = 0.55  # shoulder point to elbow axis
FOREARM = 0.30  # elbow axis to wrist point
HAND = 0.09  # wrist point to the end-effector site

#: each joint's axis in its link's frame (all links start aligned with the world frame)
JOINT_AXES = ("z", "y", "z", "y", "z", "y", "z")
#: the WAM's joint ranges (rad)
JOINT_LIMITS = np.array([
    [-2.6, 2.6], [-2.0, 2.0], [-2.8, 2.8], [-0.9, 3.1], [-4.76, 1.24], [-1.6, 1.6], [-3.0, 3.0],
])
LINKS = tuple(f"link{i}" for i in range(1, 8))

#: each link's capsule in its own frame: (from, to, radius); the joint sits at the origin.
#: Links 1, 2 (shoulder) and 5, 6 (wrist) share a joint point; their capsules point different
#: ways (down the turret, across y, across x, across y) so each has a part no other link has.
LINK_CAPSULES: dict[str, tuple[tuple[float, float, float], tuple[float, float, float], float]] = {
    "link1": ((0, 0, -0.12), (0, 0, -0.04), 0.06),  # the shoulder turret above the base
    "link2": ((0, -0.08, 0), (0, 0.08, 0), 0.05),  # the shoulder pitch housing
    "link3": ((0, 0, 0.08), (0, 0, UPPER_ARM - 0.08), 0.05),  # the upper arm
    "link4": ((0, 0, 0.0), (0, 0, FOREARM - 0.07), 0.04),  # the forearm
    "link5": ((-0.05, 0, 0), (0.05, 0, 0), 0.035),  # the wrist yaw housing
    "link6": ((0, -0.05, 0), (0, 0.05, 0), 0.035),  # the wrist pitch housing
    "link7": ((0, 0, 0.04), (0, 0, HAND - 0.02), 0.03),  # the hand
}
#: where each link's frame (and joint) sits in its parent's frame
LINK_OFFSETS = {
    "link1": (0, 0, BASE_HEIGHT), "link2": (0, 0, 0), "link3": (0, 0, 0),
    "link4": (0, 0, UPPER_ARM), "link5": (0, 0, FOREARM), "link6": (0, 0, 0), "link7": (0, 0, 0),
}
AXIS_VECTORS = {"z": "0 0 1", "y": "0 1 0"}

CAMERA_POS = np.array([1.55, -1.35, 1.25])
CAMERA_TARGET = np.array([0.05, 0.0, 0.45])


def _vec(v: np.ndarray | tuple[float, ...]) -> str:
    return " ".join(f"{float(x):.6g}" for x in v)


def _camera_axes(pos: np.ndarray, target: np.ndarray) -> str:
    """MJCF ``xyaxes`` for a camera at ``pos`` looking at ``target`` with z up."""
    forward = (target - pos) / np.linalg.norm(target - pos)
    x = np.cross(forward, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(x, forward)
    return _vec(np.concatenate([x, y]))


def _obstacle_body(i: int, spec: dict) -> str:
    """An obstacle in a mocap body of its own: MuJoCo's broadphase bounds the world body's
    geoms where they were compiled, whereas a mocap body can be moved (``data.mocap_pos``)."""
    common = f'name="obstacle{i}" contype="0" conaffinity="1" rgba="0.55 0.35 0.25 1"'
    if spec["type"] == "box":
        geom = f'<geom type="box" size="{_vec(spec["size"])}" {common}/>'
    elif spec["type"] == "sphere":
        geom = f'<geom type="sphere" size="{spec["size"][0]:.6g}" {common}/>'
    elif spec["type"] == "capsule":  # vertical: radius, half-length
        geom = f'<geom type="capsule" size="{_vec(spec["size"][:2])}" {common}/>'
    else:
        raise ValueError(f"unknown obstacle type {spec['type']!r}")
    return f'<body name="obstacle{i}" mocap="true" pos="{_vec(spec["pos"])}">{geom}</body>'


def arm_xml(balls: np.ndarray, obstacles: list[dict], ball_radius: float = 0.035,
            offscreen: tuple[int, int] = (640, 480)) -> str:
    """The whole scene: table, light, camera, the arm, the task's balls and obstacles.

    ``obstacles``: dicts with ``type`` (box, sphere, capsule), ``pos`` and ``size`` (MJCF's
    sizes: box half-extents, sphere radius, capsule radius and half-length); ``offscreen``:
    the largest (width, height) a ``mujoco.Renderer`` may ask for."""
    colours = ("0.95 0.75 0.1 1", "0.2 0.6 0.95 1", "0.85 0.3 0.8 1", "0.9 0.9 0.9 1")
    ball_geoms = "\n    ".join(
        f'<geom name="ball{k}" type="sphere" size="{ball_radius:.6g}" pos="{_vec(p)}" '
        f'contype="0" conaffinity="0" rgba="{colours[min(k, len(colours) - 1)]}"/>'
        for k, p in enumerate(balls))
    obstacle_bodies = "\n    ".join(_obstacle_body(i, o) for i, o in enumerate(obstacles))

    def link(i: int) -> str:
        name = LINKS[i]
        a, b, r = LINK_CAPSULES[name]
        lo, hi = JOINT_LIMITS[i]
        shade = "0.75 0.77 0.8 1" if i % 2 == 0 else "0.35 0.37 0.42 1"
        inner = link(i + 1) if i + 1 < len(LINKS) else (
            f'<site name="ee" pos="0 0 {HAND:.6g}" size="0.012" rgba="1 0.2 0.2 1"/>')
        return (f'<body name="{name}" pos="{_vec(LINK_OFFSETS[name])}">'
                f'<joint name="j{i + 1}" type="hinge" axis="{AXIS_VECTORS[JOINT_AXES[i]]}" '
                f'range="{lo:.6g} {hi:.6g}" limited="true"/>'
                f'<geom name="{name}" type="capsule" fromto="{_vec(a)} {_vec(b)}" size="{r:.6g}" '
                f'contype="1" conaffinity="0" mass="1" rgba="{shade}"/>'
                f'{inner}</body>')

    return f"""<mujoco model="explab_arm">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.01" gravity="0 0 0"/>
  <visual><global offwidth="{offscreen[0]}" offheight="{offscreen[1]}"/><quality shadowsize="4096"/><headlight ambient="0.35 0.35 0.35" diffuse="0.4 0.4 0.4"/></visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.82 0.8 0.76" rgb2="0.72 0.7 0.66"
             width="256" height="256"/>
    <material name="table" texture="grid" texrepeat="8 8"/>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.55 0.65 0.8" rgb2="0.95 0.95 0.97"
             width="64" height="64"/>
  </asset>
  <worldbody>
    <light name="sun" pos="0.5 -0.5 3" dir="-0.15 0.15 -1" directional="true" diffuse="0.8 0.8 0.8"/>
    <camera name="view" pos="{_vec(CAMERA_POS)}" xyaxes="{_camera_axes(CAMERA_POS, CAMERA_TARGET)}" fovy="50"/>
    <geom name="table" type="plane" size="1.6 1.6 0.05" material="table" contype="0" conaffinity="0"/>
    <body name="base" pos="0 0 0">
      <geom name="base" type="cylinder" size="0.1 0.085" pos="0 0 0.085" contype="0" conaffinity="0"
            rgba="0.3 0.3 0.33 1"/>
      {link(0)}
    </body>
    {ball_geoms}
    {obstacle_bodies}
  </worldbody>
</mujoco>
"""
