"""A learner that is broken must fail this test; a working one must pass it quickly."""

from __future__ import annotations

import pytest

from explab.config import build_config
from explab.training import Trainer

OVERRIDES = [
    "env.id=minigrid:MiniGrid-Empty-5x5-v0",
    "env.num_envs=8",
    "ppo.num_steps=64",
    "ppo.lr=1e-3",
    "total_steps=24576",
    "eval.every_steps=0",
    "eval.episodes=20",
    "eval.num_envs=4",
    "progress=false",
    "tensorboard=false",
    "checkpoint_every_steps=0",
]


def _final_return(tmp_path, name: str) -> float:
    cfg = build_config(overrides=[*OVERRIDES, f"run_root={tmp_path}", f"name={name}"])
    trainer = Trainer(cfg)
    try:
        return trainer.train()["eval/return"]
    finally:
        trainer.close()


@pytest.mark.slow
def test_ppo_solves_empty_5x5(tmp_path):
    # The shortest path takes 4 actions: return 1 - 0.9 * 4 / 100 = 0.964. A random policy
    # scores about 0.3 here, so 0.9 needs a policy that walks almost straight to the goal.
    assert _final_return(tmp_path, "ok") >= 0.9


@pytest.mark.slow
def test_broken_ppo_fails(tmp_path, monkeypatch):
    from explab.agents import base

    original = base.two_stream_advantages

    def inverted(learner, buf, last_ext, last_int, lam):  # ascends the wrong way: a sign error
        original(learner, buf, last_ext, last_int, lam)
        buf.advantages = -buf.advantages

    monkeypatch.setattr(base, "two_stream_advantages", inverted)
    assert _final_return(tmp_path, "broken") < 0.5


def _a2c_cartpole(tmp_path, name: str, steps: int, *extra: str) -> float:
    cfg = build_config(overrides=[
        "algo=a2c", "env.id=gym:CartPole-v1", "env.num_envs=8", "model.hidden=[64,64]",
        f"total_steps={steps}", "eval.every_steps=0", "eval.episodes=10", "eval.num_envs=5",
        "eval.deterministic=true", "progress=false", "tensorboard=false",
        "checkpoint_every_steps=0", f"run_root={tmp_path}", f"name={name}", *extra])
    trainer = Trainer(cfg)
    try:
        return trainer.train()["eval/return"]
    finally:
        trainer.close()


@pytest.mark.slow
def test_a2c_learns_cartpole_and_a_frozen_one_does_not(tmp_path):
    # A random policy balances about 22 steps. The cartpole-a2c preset's settings (20-step
    # rollouts, RMSprop 7e-4, entropy 0.01, clip 40) pass 200 by 40k steps (docs/results.md).
    assert _a2c_cartpole(tmp_path, "ok", 40_000) > 120
    assert _a2c_cartpole(tmp_path, "frozen", 8_000, "a2c.lr=0") < 60
