"""Per-episode numbers a suite reports (``ep_*`` in the final info) and metrics rows that
summarise several updates (``log_every_steps``)."""

from __future__ import annotations

import csv
import math

import gymnasium as gym
import numpy as np
import pytest

from explab.config import build_config
from explab.errors import ConfigError
from explab.training import Trainer


class CountingEnv(gym.Env):
    """Episodes of 5 steps; at the end, ``ep_left`` counts the steps with action 0."""

    observation_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
    action_space = gym.spaces.Discrete(2)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self.t, self.left = 0, 0
        return np.zeros(2, np.float32), {}

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict]:
        self.t += 1
        self.left += int(action == 0)
        info = {}
        done = self.t == 5
        if done:
            info = {"ep_left": float(self.left), "ep_return": -1.0}  # the second clashes
        return np.full(2, self.t / 5, np.float32), float(action), done, False, info


gym.register("ExplabTest-Counting-v0", entry_point=CountingEnv)


def _cfg(tmp_path, *extra: str):
    return build_config(None, None, [
        "env.id=gym:ExplabTest-Counting-v0", "env.num_envs=2", "ppo.num_steps=10",
        "ppo.num_minibatches=1", "ppo.epochs=1", "total_steps=200", "eval.every_steps=100",
        "eval.episodes=4", "eval.num_envs=2", "progress=false", "tensorboard=false",
        f"run_root={tmp_path}", "checkpoint_every_steps=1000", *extra])


def _rows(path) -> list[dict[str, str]]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_suite_numbers_are_averaged_per_episode_in_training_and_evaluation(tmp_path):
    with Trainer(_cfg(tmp_path)) as tr:
        tr.train()
        train, ev = _rows(tr.run_dir / "metrics.csv"), _rows(tr.run_dir / "eval.csv")
    # every update of 20 steps ends 4 episodes of 5 steps, each with 0..5 steps of action 0
    lefts = [float(r["train/left"]) for r in train]
    assert all(0.0 <= x <= 5.0 for x in lefts) and len(set(lefts)) > 1
    # a suite's ep_return cannot overwrite evaluation's return column (in training the
    # trainer's is train/episode_return, so there it keeps its plain name)
    assert {float(r["train/return"]) for r in train} == {-1.0}
    assert all(float(r["train/episode_return"]) == 5.0 - float(r["train/left"]) for r in train)
    assert len(ev) == 2 and all(0.0 <= float(r["eval/left"]) <= 5.0 for r in ev)
    assert all(float(r["eval/return"]) == 5.0 - float(r["eval/left"]) for r in ev)
    assert {float(r["eval/ep_return"]) for r in ev} == {-1.0}


def test_log_every_steps_summarises_updates_without_losing_episodes(tmp_path):
    per_update = []
    for every in (0, 60):
        with Trainer(_cfg(tmp_path / str(every), f"log_every_steps={every}")) as tr:
            tr.train()
            per_update.append(_rows(tr.run_dir / "metrics.csv"))
    each, grouped = per_update
    assert [int(r["step"]) for r in each] == list(range(20, 201, 20))
    # a row when a multiple of 60 is crossed, and at the last update (the final checkpoint)
    assert [int(r["step"]) for r in grouped] == [60, 120, 180, 200]
    n_each = sum(float(r["train/episodes"]) for r in each)
    n_grouped = sum(float(r["train/episodes"]) for r in grouped)
    assert n_each == n_grouped == 40
    # the same run underneath: episode returns weigh alike in both logs
    ret = lambda rows: sum(float(r["train/episode_return"]) * float(r["train/episodes"]) for r in rows)
    assert math.isclose(ret(each), ret(grouped))
    # a learner metric is the mean over the updates a row covers
    loss = [float(r["loss/v_ext"]) for r in each]
    assert math.isclose(float(grouped[0]["loss/v_ext"]), float(np.mean(loss[:3])), rel_tol=1e-9)


def test_log_every_steps_with_the_progress_bar(tmp_path):
    """Updates that write no row still move the bar (its speed is the last row's)."""
    with Trainer(_cfg(tmp_path, "log_every_steps=60", "progress=true")) as tr:
        tr.train()
        assert [int(r["step"]) for r in _rows(tr.run_dir / "metrics.csv")] == [60, 120, 180, 200]


def test_log_every_steps_must_not_be_negative(tmp_path):
    with pytest.raises(ConfigError, match="log_every_steps"):
        _cfg(tmp_path, "log_every_steps=-5")
