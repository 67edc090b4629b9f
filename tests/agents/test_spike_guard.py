"""a2c.skip_spikes: an update whose gradient norm is far above the recent ones is not taken
(core/spike_guard.py), the decision is logged, and a resumed run decides as the unbroken one."""

from __future__ import annotations

import csv
import math

import pytest
from helpers import assert_resume_matches, trained

from explab.config import build_config
from explab.core.spike_guard import SpikeGuard
from explab.errors import ConfigError


def test_the_guard_waits_for_a_history_then_skips_what_is_far_above_its_median():
    g = SpikeGuard(10.0, window=8, min_history=4)
    assert not any(g.skip(x) for x in (1.0, 1.0, 50.0, 1.0))  # too little history for a verdict
    assert g.skip(20.0) and not g.skip(5.0)  # median 1: 20 is over 10x, 5 is not
    assert not g.skip(math.nan) and len(g.history) == 6  # a NaN is no verdict and no history
    for _ in range(8):  # a lasting change of scale is followed: the median catches up
        g.skip(30.0)
    assert not g.skip(40.0)
    other = SpikeGuard(10.0, window=8, min_history=4)
    other.load_state_dict(g.state_dict())
    assert list(other.history) == list(g.history)


def _cfg(tmp_path, *extra: str):
    return build_config(overrides=[
        "algo=a2c", "env.id=gym:CartPole-v1", "env.num_envs=2", "model.encoder=mlp",
        "model.hidden=[16]", "a2c.num_steps=8", "total_steps=960", "eval.every_steps=0",
        "checkpoint_every_steps=320", "progress=false", "tensorboard=false",
        f"run_root={tmp_path}", *extra])


def test_a2c_skips_the_updates_the_guard_names_and_logs_them(tmp_path):
    # a ratio just above 1: about half the updates after the first 20 are over the median
    steps: list[int] = []

    def count_steps(tr):
        step = tr.learner.optimizer.step

        def counted(*a, **kw):
            steps.append(1)
            return step(*a, **kw)

        tr.learner.optimizer.step = counted

    trained(_cfg(tmp_path, "a2c.skip_spikes=1.0001"), tmp_path / "run", before=count_steps)
    with open(tmp_path / "run" / "metrics.csv") as f:
        skipped = [float(r["a2c/skipped"]) for r in csv.DictReader(f)]
    assert len(skipped) == 60 and set(skipped) == {0.0, 1.0}
    assert skipped[:20] == [0.0] * 20  # no verdict before 20 updates
    assert len(steps) == skipped.count(0.0)  # a skipped update leaves the optimiser alone


def test_a_resumed_run_skips_as_the_unbroken_one(tmp_path):
    assert_resume_matches(_cfg(tmp_path, "a2c.skip_spikes=1.0001"), tmp_path, stop_at=320)


def test_a_ratio_of_one_or_less_is_refused_with_the_key():
    with pytest.raises(ConfigError, match="a2c.skip_spikes"):
        build_config(overrides=["algo=a2c", "a2c.skip_spikes=1.0"])
