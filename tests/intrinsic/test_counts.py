"""Pseudo-counts: the SimHash codes, the episodic and lifelong tables, the bonus of each
mode, per-env episode resets, an exact resume and the section's errors."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from helpers import assert_bonus_resumes_exactly, assert_one_line_config_error

from explab.core.rollout import Transitions
from explab.intrinsic.counts import Counts, CountsConfig, SimHash

VEC = gym.spaces.Box(-10.0, 10.0, (4,), np.float32)
ACT = gym.spaces.Discrete(3)


def _counts(n: int = 1, seed: int = 0, **kw) -> Counts:
    torch.manual_seed(seed)
    return Counts(VEC, ACT, n, CountsConfig(**kw))


def _points(k: int) -> torch.Tensor:
    """``k`` observations far apart (distinct codes at the default 32 bits)."""
    return torch.randn(k, 4, generator=torch.Generator().manual_seed(7)) * 5


def _walk(visits: list[list[int]], starts: list[list[int]] | None = None) -> Transitions:
    """``visits[t][n]``: which point env ``n``'s successor at step ``t`` is; its observation at
    ``t`` is the successor of ``t - 1`` (point 0 first)."""
    p = _points(1 + max(max(v) for v in visits))
    idx = torch.tensor(visits)
    nxt = p[idx]
    obs = torch.cat([p[torch.zeros(1, idx.shape[1], dtype=torch.long)], nxt[:-1]])
    st = torch.zeros(idx.shape) if starts is None else torch.tensor(starts, dtype=torch.float32)
    return Transitions.from_next_obs(obs, nxt, episode_starts=st)


def test_simhash_codes_are_stable_and_tell_apart_what_differs():
    torch.manual_seed(0)
    h = SimHash((4,), 64, pixels=False)
    p = _points(50)
    codes = h.codes(p)
    assert len(set(codes.tolist())) == 50
    assert torch.equal(h.codes(p * 3.0), codes)  # sign(A x): a scale changes no bit
    assert torch.equal(h.codes(p + 1e-5), codes)  # near-identical observations share a code
    one_bit = SimHash((4,), 1, pixels=False)
    assert len(set(one_bit.codes(p).tolist())) == 2  # one bit: two codes, so big counts


def test_the_bonus_falls_with_repeated_visits_in_every_mode():
    walk = _walk([[1], [1], [1], [1]])  # point 1 four times (the episode opened at point 0)
    product = _counts(mode="product").compute(walk)[:, 0]
    episodic = _counts(mode="episodic").compute(walk)[:, 0]
    lifelong = _counts(mode="lifelong").compute(walk)[:, 0]
    n = torch.arange(1, 5, dtype=torch.float32)
    torch.testing.assert_close(episodic, n.rsqrt())
    torch.testing.assert_close(lifelong, n.rsqrt())
    torch.testing.assert_close(product, 1.0 / n)
    first = _counts(mode="episodic", episodic_form="first_visit").compute(walk)[:, 0]
    assert first.tolist() == [1.0, 0.0, 0.0, 0.0]


def test_the_episodes_first_observation_is_counted():
    back = _counts(mode="episodic").compute(_walk([[1], [0]]))[:, 0]  # out and back to the start
    torch.testing.assert_close(back, torch.tensor([1.0, 2 ** -0.5]))


def test_an_episode_start_resets_that_envs_episodic_count_only():
    c = _counts(n=2, mode="product")
    c.compute(_walk([[1, 1], [1, 1]], starts=[[1, 1], [0, 0]]))
    # env 1 opens a new episode at step 1 (its first observation, point 1, counted first);
    # env 0 goes on with its own. Both feed the one lifelong table, env 0 first at each step.
    b = c.compute(_walk([[1, 1], [1, 1]], starts=[[0, 0], [0, 1]]))
    n_life = torch.tensor([[5.0, 6.0], [7.0, 9.0]])
    n_ep = torch.tensor([[3.0, 3.0], [4.0, 2.0]])
    torch.testing.assert_close(b, (n_life * n_ep).rsqrt())
    assert c.episodic and not _counts(mode="lifelong").episodic


def test_lifelong_counts_survive_an_episode_end():
    c = _counts(mode="lifelong")
    c.compute(_walk([[1], [1]], starts=[[1], [0]]))
    b = c.compute(_walk([[1]], starts=[[1]]))
    torch.testing.assert_close(b[0], torch.tensor([3.0]).rsqrt())


def test_a_resume_gives_the_same_bonuses():
    g = torch.Generator().manual_seed(3)

    def batch() -> Transitions:
        visits = torch.randint(0, 6, (8, 3), generator=g).tolist()
        starts = (torch.rand(8, 3, generator=g) < 0.2).int().tolist()
        return _walk(visits, starts)

    assert_bonus_resumes_exactly(lambda seed: _counts(n=3, seed=seed), [batch() for _ in range(5)], split=2)


@pytest.mark.parametrize(("override", "needle"), [
    ("intrinsic.counts.bits=0", "'intrinsic.counts.bits' must lie in [1, 64]"),
    ("intrinsic.counts.bits=65", "'intrinsic.counts.bits' must lie in [1, 64]"),
    ("intrinsic.counts.mode=both", "'intrinsic.counts.mode'"),
    ("intrinsic.counts.episodic_form=log", "'intrinsic.counts.episodic_form'"),
])
def test_bad_settings_are_one_clear_error(override, needle):
    assert_one_line_config_error("counts", override, needle)
