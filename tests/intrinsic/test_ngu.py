"""NGU: the episodic kNN reward (falling with repeated visits, per env, reset at episode
starts), the lifelong multiplier normalised by running mean and std and clipped to [1, L],
an exact resume and the section's errors (RND's keys under intrinsic.ngu.rnd.)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from helpers import assert_bonus_resumes_exactly, assert_one_line_config_error, random_transitions

from explab.core.rollout import Transitions
from explab.intrinsic.ngu import NGU, NGUConfig, NGURNDConfig

VEC = gym.spaces.Box(-10.0, 10.0, (4,), np.float32)
ACT = gym.spaces.Discrete(3)


def _ngu(n: int = 1, seed: int = 0, **kw) -> NGU:
    torch.manual_seed(seed)
    rnd = NGURNDConfig(hidden=[16], embed_dim=8, update_proportion=1.0)
    kw = {"feature_dim": 4, "encoder_hidden": [16], "hidden": [16], "capacity": 64, "rnd": rnd, **kw}
    return NGU(VEC, ACT, n, NGUConfig(**kw))


def _stub(m: NGU, errors: torch.Tensor | None = None) -> NGU:
    """Features are the observations; RND's error is ``errors`` (else a constant)."""
    m._features = lambda obs: obs.float().flatten(1)  # type: ignore[method-assign]
    if errors is not None:
        m.rnd.compute = lambda batch: errors  # type: ignore[method-assign]
    return m


def _batch(obs: torch.Tensor, nxt: torch.Tensor, starts: torch.Tensor | None = None) -> Transitions:
    starts = torch.zeros(obs.shape[:2]) if starts is None else starts
    return Transitions.from_next_obs(obs, nxt, episode_starts=starts, actions=torch.zeros(obs.shape[:2], dtype=torch.long))


def _repeat(x: torch.Tensor, T: int, N: int = 1) -> Transitions:
    seq = x.view(1, 1, -1).repeat(T, N, 1)
    return _batch(seq, seq)


def test_the_episodic_reward_falls_with_repeated_visits_and_a_start_resets_one_env():
    m = _stub(_ngu(n=2), errors=torch.ones(6, 2))
    x = torch.tensor([1.0, 2.0, 0.0, 0.0])
    b = m.compute(_repeat(x, 6, 2))
    assert (b[1:, 0] <= b[:-1, 0]).all() and b[-1, 0] < 0.6 * b[0, 0]
    starts = torch.zeros(6, 2)
    starts[0, 1] = 1.0
    y = torch.tensor([5.0, -3.0, 1.0, 0.0])
    seq = torch.stack([x.repeat(6, 1), x.repeat(6, 1)], dim=1)
    seq[0, 1] = y  # env 1's new episode opens elsewhere: x is new to it again
    again = m.compute(_batch(seq, x.view(1, 1, -1).repeat(6, 2, 1), starts))
    assert again[0, 1] > 1.5 * again[0, 0]


def test_the_lifelong_multiplier_is_normalised_and_clipped_to_one_and_l():
    x = torch.tensor([1.0, 2.0, 0.0, 0.0])
    errors = torch.tensor([[1.0], [1.0], [1.0], [1.0], [1.0], [1.0], [1.0], [100.0]])
    base = _stub(_ngu(), errors=torch.zeros(8, 1)).compute(_repeat(x, 8))  # alpha = 1: r_ep alone
    m = _stub(_ngu(), errors=errors)
    b = m.compute(_repeat(x, 8))
    mean, std = errors.mean(), errors.std(unbiased=False)
    alpha = 1 + (errors[:, 0] - mean) / std
    assert alpha[-1] > 2.5 and (alpha[:-1] < 1).all()
    expected = base[:, 0] * alpha.clamp(1.0, 5.0)
    torch.testing.assert_close(b[:, 0], expected, rtol=1e-3, atol=1e-6)
    capped = _stub(_ngu(max_multiplier=2.0), errors=errors).compute(_repeat(x, 8))
    torch.testing.assert_close(capped[-1, 0], 2.0 * base[-1, 0], rtol=1e-3, atol=1e-6)


def test_a_resume_gives_the_same_bonuses():
    batches = random_transitions(4, 8, 3, 4, seed=2)
    assert_bonus_resumes_exactly(lambda seed: _ngu(n=3, seed=seed), batches, split=2)


@pytest.mark.parametrize(("override", "needle"), [
    ("intrinsic.ngu.max_multiplier=0.5", "'intrinsic.ngu.max_multiplier' must be >= 1"),
    ("intrinsic.ngu.k=0", "'intrinsic.ngu.k' must be positive"),
    ("intrinsic.ngu.rnd.epochs=0", "'intrinsic.ngu.rnd.epochs' must be positive"),  # RND's keys, NGU's name
])
def test_bad_settings_are_one_clear_error(override, needle):
    assert_one_line_config_error("ngu", override, needle)
