"""A learner that is broken must fail this test; a working one must pass it quickly."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from helpers import LEARNING_OVERRIDES

from explab.config import build_config
from explab.training import Trainer

OVERRIDES = LEARNING_OVERRIDES


def _final_return(tmp_path, name: str) -> float:
    cfg = build_config(overrides=[*OVERRIDES, f"run_root={tmp_path}", f"name={name}"])
    with Trainer(cfg) as trainer:
        return trainer.train()["eval/return"]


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
    with Trainer(cfg) as trainer:
        return trainer.train()["eval/return"]


@pytest.mark.slow
def test_a2c_learns_cartpole_and_a_frozen_one_does_not(tmp_path):
    # A random policy balances about 22 steps. The cartpole-a2c preset's settings (20-step
    # rollouts, RMSprop 7e-4, entropy 0.01, clip 40) pass 200 by 40k steps (docs/results.md).
    assert _a2c_cartpole(tmp_path, "ok", 40_000) > 120
    assert _a2c_cartpole(tmp_path, "frozen", 8_000, "a2c.lr=0") < 60


SMALL_ROOMS = "MiniGrid-SequentialRooms-S3-test-v0"


def _thesis_rnd_small_rooms(tmp_path, name: str):
    """The thesis's PPO + RND (Appendix A: 8 envs x 500 steps, 80 actor, critic and predictor
    iterations, intrinsic weight 0.2) on sequential rooms with 3 x 3 rooms and the full
    symbolic grid. The default 4 x 4 rooms take longer than a test may: there the thesis
    agent on its pixel view first stepped on the goal after 240k-332k steps (seeds 0-2 of
    the full sweep, docs/results.md)."""
    import gymnasium as gym

    from explab.experiments.presets import get_preset

    if SMALL_ROOMS not in gym.registry:
        gym.register(id=SMALL_ROOMS, entry_point="explab.envs.minigrid.thesis_grids:SequentialRoomsEnv",
                     kwargs={"room_size": 3})
    cfg = build_config(get_preset("thesis-seqrooms-rnd"), overrides=[
        f"env.id=minigrid:{SMALL_ROOMS}", "minigrid.obs=full", "minigrid.features=none",
        "total_steps=100000", "eval.every_steps=0", "progress=false", "tensorboard=false",
        "checkpoint_every_steps=0", f"run_root={tmp_path}", f"name={name}"])
    return Trainer(cfg)


@pytest.mark.slow
def test_thesis_ppo_rnd_reaches_the_goal_of_sequential_rooms(tmp_path):
    # Two doors to open and 23 actions at best (return 1 - 0.9 * 23 / 260 = 0.92). The
    # untrained policy reaches the goal in few of its 50 evaluation episodes; after 100k
    # steps most of them must. Seeds 0 and 1 of this config (evaluated every 25k on the
    # way): 96 % and 98 % of the episodes at the goal, returns 0.62 and 0.59, 2.6-2.8 min
    # each with four processes on this VM's two cores.
    untrained = _thesis_rnd_small_rooms(tmp_path, "untrained")
    try:
        before = untrained.evaluate()["eval/success"]
    finally:
        untrained.close()
    trainer = _thesis_rnd_small_rooms(tmp_path, "trained")
    try:
        after = trainer.train()
    finally:
        trainer.close()
    assert before <= 0.2
    assert after["eval/success"] >= 0.6
    assert after["eval/return"] >= 0.3


class MelonRoom(gym.Env):
    """Stairway to Melon's melon alone, as a 10 x 10 room: +20 on reaching the far corner,
    which ends the episode, else nothing for 525 steps; doom4's no-op, forward, left and
    right, the state one-hot. A random policy reaches it in about 30 % of its episodes."""

    n, steps = 10, 525
    observation_space = gym.spaces.Box(0, 1, (n * n + 4,), np.float32)
    action_space = gym.spaces.Discrete(4)

    def _obs(self) -> np.ndarray:
        o = np.zeros(self.observation_space.shape, np.float32)
        o[self.x * self.n + self.y], o[self.n * self.n + self.heading] = 1, 1
        return o

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self.x = self.y = self.heading = self.t = 0
        return self._obs(), {}

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict]:
        self.t += 1
        if action == 1:
            dx, dy = ((1, 0), (0, 1), (-1, 0), (0, -1))[self.heading]
            self.x, self.y = min(max(self.x + dx, 0), self.n - 1), min(max(self.y + dy, 0), self.n - 1)
        elif action in (2, 3):
            self.heading = (self.heading + (1 if action == 2 else -1)) % 4
        melon = self.x == self.y == self.n - 1
        end = melon or self.t >= self.steps
        return self._obs(), 20.0 * melon, melon, end and not melon, {"is_success": melon} if end else {}


@pytest.mark.slow
def test_the_vizdoom_a2c_learns_a_lone_terminal_reward_of_20(tmp_path):
    """Issue 44's ladder asks whether the learner is wrong for the melon's reward (+20 once,
    at the step that ends the episode; 20-step rollouts; the value loss on 20 points).
    With the ViZDoom/lab3d presets' A2C settings on a fully observed stand-in, it is not.
    Measured over the last 100 training episodes (seed 0): 0.96 at 90k steps and 1.00 from
    110k (200k run); 0.99 at 80k overlapped (env.vectorization=worker, overlap=true); with
    an LSTM of 256, 0.96 at 30k. Frozen (lr 0) it stays near random's 30 %."""
    from explab.experiments.presets.vizdoom import DOOM_BASE
    from explab.training.metrics import read_csv

    gym.register("explab-test/MelonRoom-v0", entry_point=MelonRoom)
    a2c = [f"a2c.{k}={v}" for k, v in DOOM_BASE["a2c"].items()]

    def last_100_success(name: str, steps: int, *extra: str) -> float:
        cfg = build_config(overrides=[
            "algo=a2c", "env.id=gym:explab-test/MelonRoom-v0", "env.num_envs=16", "model.hidden=[64]",
            *a2c, f"total_steps={steps}", "eval.every_steps=0", "eval.episodes=0", "progress=false",
            "tensorboard=false", "checkpoint_every_steps=0", "torch_threads=1", "log_every_steps=5000",
            f"run_root={tmp_path}", f"name={name}", *extra])
        with Trainer(cfg) as trainer:
            trainer.train()
            rows = [r for r in read_csv(trainer.run_dir / "metrics.csv") if r.get("train/episodes", 0) > 0]
        episodes = successes = 0.0
        for r in reversed(rows):  # the last rows holding 100 episodes or more
            episodes += r["train/episodes"]
            successes += r["train/success"] * r["train/episodes"]
            if episodes >= 100:
                break
        return successes / episodes

    assert last_100_success("a2c", 100_000) >= 0.9
    assert last_100_success("frozen", 20_000, "a2c.lr=0") < 0.5
