"""NovelD: the novelty difference on RND's L2 error, its episodic restriction (per env, reset at
episode starts), falling with training, an exact resume and the section's errors."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from helpers import assert_bonus_resumes_exactly, assert_one_line_config_error, random_transitions

from explab.core.rollout import Transitions
from explab.intrinsic.noveld import NovelD, NovelDConfig

VEC = gym.spaces.Box(-10.0, 10.0, (4,), np.float32)
ACT = gym.spaces.Discrete(3)


def _noveld(n: int = 1, seed: int = 0, **kw) -> NovelD:
    torch.manual_seed(seed)
    kw = {"hidden": [16], "embed_dim": 8, "update_proportion": 1.0, "lr": 1e-2, **kw}
    return NovelD(VEC, ACT, n, NovelDConfig(**kw))


def _batch(obs: torch.Tensor, nxt: torch.Tensor, starts: torch.Tensor | None = None) -> Transitions:
    starts = torch.zeros(obs.shape[:2]) if starts is None else starts
    return Transitions.from_next_obs(obs, nxt, episode_starts=starts, actions=torch.zeros(obs.shape[:2], dtype=torch.long))


def test_the_bonus_is_the_novelty_difference_on_first_visits():
    nd = _noveld(alpha=0.5)
    g = torch.Generator().manual_seed(0)
    o = torch.randn(6, 1, 4, generator=g) * 3
    o[4] = o[2]  # the successor of step 3 is one the episode saw at step 1
    batch = _batch(o[:-1], o[1:])
    bonus = nd.compute(batch)[:, 0]
    n_now = (nd.bonus(o[:-1, 0]) * 8).sqrt()
    n_next = (nd.bonus(o[1:, 0]) * 8).sqrt()  # N is the L2 norm: bonus() is RND's mean square
    torch.testing.assert_close(n_next, (nd.target(nd._norm(o[1:, 0])) - nd.predictor(nd._norm(o[1:, 0]))).norm(dim=1))
    expected = (n_next - 0.5 * n_now).clamp(min=0)
    expected[3] = 0.0  # not a first visit in the episode
    torch.testing.assert_close(bonus, expected)
    assert (bonus[[0, 1, 2, 4]] >= 0).all() and bonus[3] == 0


def test_an_episode_start_lifts_the_restriction_in_that_env_only():
    nd = _noveld(n=2, alpha=0.0)
    x = torch.full((1, 2, 4), 2.0)
    same = _batch(x.repeat(3, 1, 1), x.repeat(3, 1, 1))
    assert (nd.compute(same) == 0).sum() == 6  # one observation over and over: visited already
    starts = torch.zeros(3, 2)
    starts[1, 1] = 1.0
    b = nd.compute(_batch(x.repeat(3, 1, 1), x.repeat(3, 1, 1), starts))
    assert b[:, 0].eq(0).all()
    # env 1's new episode opens on the observation, so its successor is a revisit too: a
    # different successor right after the start is a first visit
    y = x.clone().repeat(3, 1, 1)
    y[1, 1] = -2.0
    b = nd.compute(_batch(x.repeat(3, 1, 1), y, starts))
    assert b[1, 1] > 0 and b[1, 0] == 0 and b[2].eq(0).all()


def test_the_bonus_falls_where_the_predictor_has_trained():
    nd = _noveld(n=8, alpha=0.5)
    g = torch.Generator().manual_seed(1)
    seen = torch.randn(33, 8, 4, generator=g) * 3
    starts = torch.zeros(32, 8)
    starts[0] = 1.0  # each scoring is a fresh episode, so every successor is a first visit
    familiar = _batch(seen[:-1], seen[1:], starts)
    nd.warmup(seen.reshape(-1, 4))
    before = nd.compute(familiar).mean()
    for _ in range(20):
        nd.update(familiar)
    assert nd.compute(familiar).mean() < 0.5 * before


def test_a_resume_gives_the_same_bonuses():
    batches = random_transitions(4, 8, 3, 4, seed=2)
    assert_bonus_resumes_exactly(lambda seed: _noveld(n=3, seed=seed), batches, split=2)


@pytest.mark.parametrize(("override", "needle"), [
    ("intrinsic.noveld.alpha=-0.5", "'intrinsic.noveld.alpha' must be >= 0"),
    ("intrinsic.noveld.bits=70", "'intrinsic.noveld.bits' must lie in [1, 64]"),
    ("intrinsic.noveld.epochs=0", "'intrinsic.noveld.epochs' must be positive"),  # RND's keys, its name
])
def test_bad_settings_are_one_clear_error(override, needle):
    assert_one_line_config_error("noveld", override, needle)
