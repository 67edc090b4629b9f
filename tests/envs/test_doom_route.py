"""The scripted spawn-to-goal route of very-sparse MyWayHome (explab.envs.doom.route): the
travel check's yardstick must actually get to the armour, and by the long way round."""

from __future__ import annotations

import numpy as np
import pytest

from explab.envs.doom import route as R

pytest.importorskip("vizdoom")

from explab.envs.doom.env import VizDoomEnv
from explab.envs.doom.udmf import map_geometry
from explab.envs.doom.wad import GOAL, VARIANTS


def test_steer_turns_the_short_way_and_walks_when_facing():
    here = np.zeros(2)
    assert R.steer(here, 0.0, (100.0, 0.0)) == R.FORWARD
    assert R.steer(here, 0.0, (0.0, 100.0)) == R.LEFT  # north of an east-facing player
    assert R.steer(here, 0.0, (0.0, -100.0)) == R.RIGHT
    assert R.steer(here, 357.0, (100.0, 5.0)) == R.FORWARD  # 6 degrees off, across the wrap
    assert R.steer(here, 350.0, (100.0, 5.0)) == R.LEFT  # 13 degrees off: a turn, the short way
    assert R.steer(here, 170.0, (-100.0, -100.0)) == R.LEFT  # 225 is 55 degrees to the left


@pytest.fixture(scope="module")
def route():
    env = VizDoomEnv("MyWayHome-VerySparse", max_episode_steps=10**9)
    try:
        yield R.drive(env)
    finally:
        env.close()


def test_the_route_reaches_the_armour_from_the_very_sparse_spawn(route):
    spawn = map_geometry().spots[VARIANTS["MyWayHome-VerySparse"].spot]
    assert route.reached
    assert np.hypot(*(route.positions[0] - spawn)) < 1.0
    assert np.hypot(*(route.positions[-1] - np.asarray(GOAL))) < 64.0
    # the long way: over 2.5 times the straight line (590 units), in under 200 steps
    assert route.length > 2.5 * np.hypot(*(np.asarray(GOAL) - spawn))
    assert route.steps < 200
    assert route.obs.shape == (route.steps + 1, 42, 42, 1)
    assert set(np.unique(route.actions)) <= {R.FORWARD, R.LEFT, R.RIGHT}


def test_the_route_is_the_same_every_time(route):
    """The same path at any reset seed (another seed changes 0.02 % of the
    frames' pixels, none of the positions), and the same frames at the same one."""
    env = VizDoomEnv("MyWayHome-VerySparse", max_episode_steps=10**9)
    try:
        other, same = R.drive(env, seed=7), R.drive(env, seed=0)
    finally:
        env.close()
    assert np.array_equal(other.actions, route.actions)
    assert np.array_equal(other.positions, route.positions)
    assert np.array_equal(same.obs, route.obs)
