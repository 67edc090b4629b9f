"""A scripted spawn-to-goal route through very-sparse MyWayHome: the travel check's yardstick
(:mod:`explab.experiments.travel`), since a bonus that rewards getting somewhere must score
the way to the armour above wandering near the start.

The route is written once, as waypoints in map coordinates (from a shortest path on the
map's floor, kept 24 units off the walls, with the corners cut where the floor allows), and
driven by a controller that turns toward the next waypoint until it faces it within a turn
step and otherwise moves forward, using the env's own actions and the player's position and
angle as the game reports them. A waypoint is passed within :data:`REACH` units.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from explab.envs.doom.engine import require_vizdoom
from explab.envs.doom.env import VizDoomEnv

#: from the very-sparse spawn (MapSpot 15, (544, -672), facing west) to the GreenArmor at
#: (1040, -352): west along the start room, north up the long corridor, east through the
#: middle rooms, north, east along the top corridor, then south into the armour's room
WAYPOINTS: tuple[tuple[float, float], ...] = (
    (470.0, -668.0), (468.0, -224.0), (524.0, -176.0), (636.0, -172.0), (688.0, -118.0),
    (692.0, -8.0), (748.0, 44.0), (984.0, 44.0), (1040.0, -8.0), (1040.0, -352.0))
REACH = 20.0  # map units: a waypoint this close is passed
#: a turn step is about 14 degrees (frame_skip 4): within half of one, the player faces it
FACING = 7.5
NOOP, FORWARD, LEFT, RIGHT = 0, 1, 2, 3  # ACTIONS' order in explab.envs.doom.env
MAX_STEPS = 400


@dataclass
class Route:
    """One drive of the route: ``obs`` ``[T + 1, ...]`` (the spawn's frame first),
    ``actions`` ``[T]``, ``positions`` ``[T + 1, 2]``, and whether the armour ended it."""

    obs: np.ndarray
    actions: np.ndarray
    positions: np.ndarray
    reached: bool

    @property
    def steps(self) -> int:
        return len(self.actions)

    @property
    def length(self) -> float:
        """Map units travelled."""
        return float(np.hypot(*np.diff(self.positions, axis=0).T).sum())


def steer(position: np.ndarray, angle: float, target: tuple[float, float]) -> int:
    """The action that brings a player at ``position`` facing ``angle`` (degrees,
    counter-clockwise from east, as Doom measures it) toward ``target``."""
    bearing = math.degrees(math.atan2(target[1] - position[1], target[0] - position[0]))
    off = (bearing - angle + 180.0) % 360.0 - 180.0
    if abs(off) <= FACING:
        return FORWARD
    return LEFT if off > 0 else RIGHT


def drive(env: VizDoomEnv, seed: int = 0, waypoints: tuple[tuple[float, float], ...] = WAYPOINTS,
          max_steps: int = MAX_STEPS) -> Route:
    """Reset ``env`` (very sparse: the one spawn and facing) and drive the route until the
    armour ends the episode, the waypoints run out or ``max_steps`` pass."""
    angle_var = require_vizdoom().GameVariable.ANGLE
    o, info = env.reset(seed=seed)
    obs, actions, positions = [o], [], [info["position"]]
    left = list(waypoints)
    reached = False
    while left and len(actions) < max_steps:
        pos = positions[-1]
        while left and math.dist(pos, left[0]) < REACH:
            left.pop(0)
        if not left:
            break
        action = steer(pos, float(env.game.get_game_variable(angle_var)), left[0])
        o, _, terminated, truncated, info = env.step(action)
        obs.append(o)
        actions.append(action)
        positions.append(info["position"])
        if terminated or truncated:
            reached = bool(info.get("is_success", False))
            break
    return Route(np.stack(obs), np.asarray(actions, np.int64), np.asarray(positions), reached)
