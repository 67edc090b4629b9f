"""a2c.eps: the optimiser's epsilon reaches RMSprop and Adam, and a value that is not positive
is one clear error. Why it matters: on a rare reward most of an LSTM's coordinates have an RMS
gradient far below 1e-5, so that epsilon, not the learning rate, sets their step."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from helpers import trained

from explab.config import build_config
from explab.errors import ConfigError
from explab.training.trainer import Trainer


def _cfg(tmp_path, *extra: str):
    return build_config(overrides=[
        "algo=a2c", "env.id=gym:CartPole-v1", "env.num_envs=2", "model.encoder=mlp",
        "model.hidden=[16]", "a2c.num_steps=8", "total_steps=16", "eval.every_steps=0",
        "progress=false", "tensorboard=false", f"run_root={tmp_path}", *extra])


@pytest.mark.parametrize("optimizer", ["rmsprop", "adam"])
def test_the_epsilon_reaches_the_optimiser(tmp_path, optimizer):
    tr = Trainer(_cfg(tmp_path, f"a2c.optimizer={optimizer}", "a2c.eps=1e-8"))
    try:
        assert tr.learner.optimizer.param_groups[0]["eps"] == 1e-8
    finally:
        tr.close()
    tr = Trainer(_cfg(tmp_path / "default", f"a2c.optimizer={optimizer}"))
    try:
        assert tr.learner.optimizer.param_groups[0]["eps"] == 1e-5  # the default is unchanged
    finally:
        tr.close()


@pytest.mark.parametrize("value", ["0", "-1e-5"])
def test_an_epsilon_that_is_not_positive_is_refused_with_the_key(value):
    with pytest.raises(ConfigError, match="a2c.eps"):
        build_config(overrides=["algo=a2c", f"a2c.eps={value}"])


def test_the_eps_diagnosis_reads_a_runs_optimiser_and_its_factors_follow_eps(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(Path(__file__).resolve().parents[2] / "benchmarks" / "diagnoses"))
    import optimizer_eps

    cfg = _cfg(tmp_path, "total_steps=64", "checkpoint_every_steps=64")
    trained(cfg, tmp_path / "run")
    lines = optimizer_eps.report(tmp_path / "run", [1e-5, 1e-8])
    assert "the run's eps 1e-05" in lines[0] and lines[1].startswith("eps 1e-05:")
    rms = np.array([1e-9, 1e-7, 1e-5, 1e-3])
    f5, f8 = optimizer_eps.step_factors(rms, 1e-5), optimizer_eps.step_factors(rms, 1e-8)
    assert f5[2] == 0.5 and (f8 >= f5).all() and f5[0] < 1e-3 < f8[0]
    sys.modules.pop("optimizer_eps", None)
