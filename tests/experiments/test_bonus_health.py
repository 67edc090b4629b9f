"""The bonus-health check (explab.experiments.health), fast version: MiniGrid FourRooms, familiar
top-left room, novel bottom-right room (purple floor, balls). Every registered method must
pass it; the first SGEM, a bonus that never learns and a collapsed posterior must not. The
full ViZDoom table is benchmarks/diagnoses/bonus_health.py (docs/results/bonus-health.md)."""

from __future__ import annotations

import contextlib
import copy

import numpy as np
import pytest
import torch

from explab.experiments.health import (
    SEEDS,
    Stream,
    build_method,
    check_health,
    check_seeds,
    minigrid_world,
    probe_bonus,
    stitch,
)
from explab.intrinsic.sgem import LEGACY
from explab.registry import METHODS, load_components

load_components()
#: what is registered when this module is collected: the built-ins and installed plugins,
#: so that a bonus added later is checked without a test of its own
REGISTERED = sorted(METHODS)


@pytest.fixture(scope="module")
def world():
    return minigrid_world(seed=0)


#: shipped methods this check shows to be weak, and why: tested to fail below, so that a
#: fix (issue 45 rebuilds EC's R-network) moves them up to the test every other method passes
KNOWN_WEAK = {"ec": "its R-network, pre-trained on 2k steps of one room, hardly tells the "
                    "other room's frames from its own: novel/familiar 1.04-1.81 over seeds"}


#: methods whose bonus is wholly episodic, with nothing lifelong to learn: training cannot
#: lower their familiar bonus (the check's drop), only the episode's own visits do. Tested
#: below to fail on the drop alone, discriminating as every method must
EPISODIC_ONLY = {"e3b": "C^-1 restarts each episode; its encoder learns what actions change, "
                        "not what was seen: familiar 50 -> 51 after training",
                 "ngu": "its lifelong multiplier is floored at 1, so training lifts the novel bonus "
                        "(towards L) but cannot take the familiar one below its episodic part: "
                        "familiar 15.6 -> 18.5"}


@pytest.mark.parametrize("method", [m for m in REGISTERED if m not in KNOWN_WEAK and m not in EPISODIC_ONLY])
def test_every_registered_bonus_falls_where_it_learned_and_not_where_it_did_not(world, method):
    health = check_seeds(world, method)
    assert health.passed, health.problems
    assert len(health.runs) == len(SEEDS)
    assert health.familiar_after < health.familiar_before
    assert health.ratio_spread[0] >= world.min_ratio


@pytest.mark.parametrize("method", sorted(EPISODIC_ONLY))
def test_a_wholly_episodic_bonus_discriminates_and_fails_only_the_drop(world, method):
    health = check_health(build_method(world, method, seed=0), world)
    assert health.problems and all("did not fall" in p for p in health.problems), health.problems
    assert health.ratio_after >= world.min_ratio and health.ratio_after >= health.ratio_before


@contextlib.contextmanager
def torch_threads(n: int):
    before = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(before)


@pytest.mark.parametrize("threads", [1, 2])
def test_ecs_weakness_shows_at_one_and_at_two_threads(world, threads):
    """One seed's verdict on EC flipped with torch's thread count (it passed at 1, the tests'
    setting, and failed at 2, torch's default here): over the seeds it fails at both, and says
    at which seed and why."""
    with torch_threads(threads):
        health = check_seeds(world, "ec")
    assert not health.passed
    assert health.ratio_spread[0] < world.min_ratio
    failed = [p for p in health.problems if "below" in p]
    assert failed and all(p.startswith("seed ") for p in failed), health.problems


def test_the_first_sgem_fails_its_ratio_falls_as_it_trains(world):
    health = check_health(build_method(world, "sgem", {"sgem": LEGACY}, seed=0), world, "sgem-v1")
    assert not health.passed
    assert any("fell with training" in p for p in health.problems), health.problems


def test_a_bonus_that_never_learns_fails(world):
    health = check_health(build_method(world, "rnd", {"rnd": {"lr": 0.0}}, seed=0), world, "rnd-lr0")
    assert any("did not fall" in p for p in health.problems), health.problems


def test_a_collapsed_posterior_fails_on_sgems_kl_floor(world):
    """A huge KL weight squeezes q onto the prior: the floor on sgem/kl catches it."""
    health = check_health(build_method(world, "sgem", {"sgem": {"beta": 50.0}}, seed=0), world)
    assert health.metrics["sgem/kl"] < 5.0
    assert any("sgem/kl" in p and "collapsed" in p for p in health.problems), health.problems


def test_a_probe_continues_the_familiar_opening_and_leaves_the_method_as_it_was(world):
    head, tail = world.head.part(0, 5), world.novel.part(0, 4)
    batch, first = stitch(head, tail)
    assert batch.num_steps == 9 and first == 4
    assert bool(batch.episode_starts[0].all()) and not bool(batch.episode_starts[1:].any())
    # the transition at the join goes from the opening's last frame to the novel one's first
    assert torch.equal(batch.obs[first], torch.from_numpy(head.obs[4]))
    assert torch.equal(batch.next_obs[first], torch.from_numpy(tail.obs[0]))
    assert torch.equal(batch.actions, torch.from_numpy(np.concatenate([head.actions, tail.actions])))
    ec = build_method(world, "ec", seed=0)  # an episodic memory, which scoring moves on
    before = copy.deepcopy(ec.state_dict())
    a = probe_bonus(ec, head, tail)
    assert probe_bonus(ec, head, tail) == a
    assert torch.equal(ec.state_dict()["memory"], before["memory"])
    assert torch.equal(ec.state_dict()["sizes"], before["sizes"])


def test_streams_cut_into_rollouts_as_a_trainer_cuts_them(world):
    s: Stream = world.train
    batches = s.batches(32)
    assert len(batches) == s.steps // 32
    assert bool(batches[0].episode_starts[0].all()) and not bool(batches[1].episode_starts.any())
    # consecutive: the next rollout opens on the last one's successor
    assert torch.equal(batches[1].obs[0], batches[0].next_obs[-1])
    # the novel room looks like no familiar one: its purple floor is in its views
    floor = 3  # MiniGrid's OBJECT_TO_IDX["floor"]
    assert (world.novel.obs[..., 0] == floor).any() and not (world.train.obs[..., 0] == floor).any()


def test_sgem_reading_a_fresh_policy_encoder_passes_too(world):
    """embed=policy: LSTM_o reads a policy encoder at its initial weights (the check has no
    policy to train it), the gradient stopped there; the bonus must still be alive."""
    method = build_method(world, "sgem", {"sgem": {"embed": "policy"}}, seed=0)
    assert method.policy_encoder is not None and method.net.obs_embed is None
    health = check_health(method, world, "sgem, policy encoder")
    assert health.passed, health.problems
