"""env.vectorization=split: a block of envs here and one per worker process, stepped at once,
must behave exactly like one SyncVectorEnv of the same envs."""

from __future__ import annotations

import numpy as np
import pytest

from explab.config import Config, build_config
from explab.envs import make_vector_env


def _cfg(mode: str, **kw) -> Config:
    # A new layout every episode and a short time limit: many resets, on both sides.
    return Config.for_env(id="minigrid:MiniGrid-DoorKey-5x5-v0", num_envs=5, layout_seed=None,
                     max_episode_steps=7, vectorization=mode, num_workers=1, **kw)


def _same(a, b, path="info"):
    if isinstance(a, dict):
        assert set(a) == set(b), path
        for k in a:
            _same(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, np.ndarray) and a.dtype == object:
        assert len(a) == len(b), path
        for x, y in zip(a, b):
            assert (x is None and y is None) or np.array_equal(x, y), path
    else:
        np.testing.assert_array_equal(a, b, err_msg=path)


@pytest.mark.parametrize("obs, mode", [("symbolic", "split"), ("rgb", "split"), ("symbolic", "worker")])
def test_split_steps_exactly_like_sync(obs, mode):
    """split: a block here and one in the worker; worker: every env in the worker (overlap)."""
    sync, split = make_vector_env(_cfg("sync", obs=obs)), make_vector_env(_cfg(mode, obs=obs))
    try:
        if mode == "worker":
            assert split.local is None and len(split.procs) == 1
        o1, i1 = sync.reset(seed=3)
        o2, i2 = split.reset(seed=3)
        np.testing.assert_array_equal(o1, o2)
        _same(i1, i2)
        rng = np.random.default_rng(0)
        ends = 0
        for _ in range(40):
            a = rng.integers(7, size=5)
            r1, r2 = sync.step(a), split.step(a)
            for x, y in zip(r1[:4], r2[:4]):
                np.testing.assert_array_equal(x, y)
            _same(r1[4], r2[4])
            ends += int((r1[2] | r1[3]).sum())
        assert ends > 5  # episode ends, with their final observations, were compared too
    finally:
        sync.close()
        split.close()


def test_split_env_states_round_trip_across_workers():
    a, b = make_vector_env(_cfg("split")), make_vector_env(_cfg("split"))
    try:
        a.reset(seed=1)
        b.reset(seed=2)
        rng = np.random.default_rng(1)
        for _ in range(3):
            a.step(rng.integers(7, size=5))
        states = a.get_attr("state")
        assert len(states) == 5
        b.set_attr("state", list(states))
        for _ in range(10):
            act = rng.integers(7, size=5)
            np.testing.assert_array_equal(a.step(act)[0], b.step(act)[0])
        assert len(a.call("layout")) == 5
    finally:
        a.close()
        b.close()


def test_a_worker_error_is_raised_here():
    from explab.envs.workers import SplitVectorEnv

    def broken():
        raise ValueError("no such env")

    import gymnasium as gym

    fns = [lambda: gym.make("CartPole-v1"), broken]  # the local block builds; the worker's fails
    with pytest.raises(RuntimeError, match="no such env"):
        SplitVectorEnv(fns, num_workers=1)


def test_num_workers_must_be_positive(overrides):
    from explab.errors import ConfigError

    with pytest.raises(ConfigError, match="env.num_workers"):
        build_config(overrides=overrides("env.vectorization=split", "env.num_workers=0"))
