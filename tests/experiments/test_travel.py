"""The travel check (explab.experiments.travel) on very-sparse MyWayHome, small version: each
registered method, trained as the bonus-health check trains it (4 envs x 200 familiar steps,
2 passes, 100 warm-up steps per env), must score the scripted spawn-to-goal route above
every random walk of its length from the spawn; the methods known to be weak must fail, and
so must the archived 10M run's R-network. The table at the health check's size is
benchmarks/diagnoses/travel_check.py (docs/results/bonus-health.md)."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("vizdoom")

from explab.experiments.health import Stream, build_method, doom_settings, fit, vizdoom_world
from explab.experiments.travel import (
    ARCHIVED_EC,
    WALKS,
    Course,
    check_travel,
    doom_course,
    episode_bonus,
    load_weights,
)
from explab.registry import METHODS, load_components

load_components()
REGISTERED = sorted(METHODS)

#: shipped methods this check shows to be weak, and why: tested to fail below, so that a
#: fix (issue 45 rebuilds EC's R-network) moves them up to the test the others pass
KNOWN_WEAK = {"ec": "its R-network judges the route's frames more surely reachable than a "
                    "random walk's, and tells pairs apart at 0.59-0.85 balanced accuracy"}


@pytest.fixture(scope="module")
def course() -> Course:
    return doom_course()


@pytest.fixture(scope="module")
def world():
    return vizdoom_world(num_envs=4, steps=200, probe=2, passes=2, warm=100, settings=doom_settings())


def test_the_course_is_the_route_and_walks_of_its_length_from_its_start(course):
    assert course.route.obs.shape[1] == 1 and course.walks.obs.shape[1] == WALKS
    assert course.walks.steps == course.route.steps > 100
    # every walk opens on the route's first frame (the one spawn and facing), then wanders
    assert all(np.abs(course.walks.obs[0, n].astype(int) - course.route.obs[0, 0]).mean() < 1.0
               for n in range(WALKS))
    assert len({course.walks.actions[:, n].tobytes() for n in range(WALKS)}) == WALKS


@pytest.mark.parametrize("method", REGISTERED)
def test_every_registered_bonus_pays_more_for_the_way_to_the_goal_than_for_wandering(course, world, method):
    m = build_method(world, method, seed=0)
    fit(m, world)
    travel = check_travel(m, course, method)
    assert len(travel.walks) == WALKS and all(np.isfinite(travel.walks))
    if method in KNOWN_WEAK:
        assert not travel.passed, f"{method} passes now: take it out of KNOWN_WEAK"
    else:
        assert travel.passed, travel.problems
        assert travel.route > travel.walk_best > 0


@pytest.mark.skipif(not ARCHIVED_EC.is_file(), reason="the archived EC run's checkpoint is not here")
def test_the_archived_10m_runs_r_network_fails_on_both_counts(course, world):
    """Issue 45's finding: its frozen R-network ranks wandering above travelling, and its
    pair accuracy is too low."""
    ec = build_method(world, "ec", seed=0)
    load_weights(ec, ARCHIVED_EC)
    travel = check_travel(ec, course, "ec, archived")
    assert travel.route < travel.walk_median < travel.walk_best
    assert 0.75 < travel.accuracy < 0.9
    assert len(travel.problems) == 2, travel.problems


def test_a_bonus_that_pays_for_distance_passes_and_one_that_pays_for_staying_fails(course, world):
    """The rule itself: a bonus of each frame's change from the episode's first (the route
    leaves the start far behind) passes; its negative fails."""

    class Drift:
        num_envs, bonus_floor, name = 4, 0.0, "drift"

        def __init__(self, sign: float) -> None:
            self.sign = sign

        def compute(self, batch):
            first = batch.obs[:1].float()
            return self.sign * (batch.next_obs.float() - first).abs().mean(dim=(2, 3, 4))

    assert check_travel(Drift(1.0), course).passed
    assert not check_travel(Drift(-1.0), course).passed


def test_walks_are_scored_as_separate_episodes_whatever_the_group(course):
    """Columns are scored in groups of the method's env count, the last group padded: a
    column's score must not depend on which group it fell in."""

    class Brightness:
        bonus_floor = 0.0

        def __init__(self, n: int) -> None:
            self.num_envs = n

        def compute(self, batch):
            return batch.next_obs.float().mean(dim=(2, 3, 4))

    walks: Stream = course.walks
    by_four = episode_bonus(Brightness(4), walks)
    assert len(by_four) == WALKS
    assert by_four == pytest.approx(episode_bonus(Brightness(WALKS), walks))
    assert by_four == pytest.approx(list(walks.obs[1:].astype(float).mean(axis=(0, 2, 3, 4))))
