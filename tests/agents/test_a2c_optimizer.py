"""a2c.eps: the optimiser's epsilon reaches RMSprop and Adam, and a value that is not positive
is one clear error. Why it matters: on a rare reward most of an LSTM's coordinates have an RMS
gradient far below 1e-5, so that epsilon, not the learning rate, sets their step."""

from __future__ import annotations

import pytest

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
