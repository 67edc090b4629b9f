"""E3B: the elliptical bonus against C's inverse taken directly, falling with repeated visits,
a per-env reset at episode starts, the inverse-dynamics encoder learning, an exact resume and
the section's errors."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from helpers import assert_bonus_resumes_exactly, assert_one_line_config_error, random_transitions

from explab.core.rollout import Transitions
from explab.intrinsic.e3b import E3B, E3BConfig

ACT = gym.spaces.Discrete(3)


def _e3b(n: int = 1, dim: int = 4, seed: int = 0, **kw) -> E3B:
    torch.manual_seed(seed)
    kw = {"feature_dim": dim, "encoder_hidden": [16], "hidden": [16], **kw}
    return E3B(gym.spaces.Box(-10.0, 10.0, (dim,), np.float32), ACT, n, E3BConfig(**kw))


def _identity(e: E3B) -> E3B:
    """Features are the observations, so that C can be written down."""
    e._features = lambda obs: obs.float().flatten(1)  # type: ignore[method-assign]
    return e


def _batch(obs: torch.Tensor, nxt: torch.Tensor, starts: torch.Tensor | None = None,
           actions: torch.Tensor | None = None) -> Transitions:
    starts = torch.zeros(obs.shape[:2]) if starts is None else starts
    actions = torch.zeros(obs.shape[:2], dtype=torch.long) if actions is None else actions
    return Transitions.from_next_obs(obs, nxt, episode_starts=starts, actions=actions)


def test_the_bonus_is_phi_c_inverse_phi_before_phi_joins():
    e = _identity(_e3b(dim=4, ridge=0.1))
    g = torch.Generator().manual_seed(0)
    o = torch.randn(301, 1, 4, generator=g)
    bonus = e.compute(_batch(o[:-1], o[1:]))[:, 0]
    C = 0.1 * torch.eye(4, dtype=torch.float64)
    C += torch.outer(o[0, 0].double(), o[0, 0].double())  # the episode's first observation joins first
    for t in (0, 1, 150, 299):
        seen = o[1:t + 1, 0].double()
        Ct = C + seen.T @ seen
        h = o[t + 1, 0].double()
        assert bonus[t].item() == pytest.approx(float(h @ torch.linalg.solve(Ct, h)), rel=1e-4)
    # after 300 rank-one updates in float32, C^-1 is still C's inverse
    final = C + o[1:, 0].double().T @ o[1:, 0].double()
    torch.testing.assert_close(e.cov_inv[0].double(), torch.linalg.inv(final), rtol=1e-3, atol=1e-5)


def test_the_bonus_falls_with_repeated_visits_and_not_for_a_new_direction():
    e = _identity(_e3b(dim=4))
    x = torch.tensor([1.0, 0.0, 0.0, 0.0])
    y = torch.tensor([0.0, 1.0, 0.0, 0.0])
    nxt = torch.stack([x, x, x, x, y])[:, None]
    obs = torch.cat([y[None, None] * 0, nxt[:-1]])  # opens on the zero vector, which adds nothing
    b = e.compute(_batch(obs, nxt))[:, 0]
    assert (b[1:4] < b[:3]).all() and b[3] < 0.1 * b[0]
    assert b[4].item() == pytest.approx(b[0].item(), rel=1e-5)  # orthogonal to all seen: as new as the first


def test_an_episode_start_resets_that_envs_covariance_only():
    e = _identity(_e3b(n=2, dim=4))
    x = torch.zeros(1, 2, 4)
    x[..., 0] = 1.0
    e.compute(_batch(x.repeat(4, 1, 1), x.repeat(4, 1, 1)))
    starts = torch.zeros(2, 2)
    starts[0, 1] = 1.0
    z = torch.zeros(2, 2, 4)  # env 1 opens on the zero vector: its C is back to ridge I
    b = e.compute(_batch(torch.where(starts[..., None].bool(), z, x.repeat(2, 1, 1)), x.repeat(2, 1, 1), starts))
    assert b[0, 1].item() == pytest.approx(1.0 / 0.1, rel=1e-5)  # h^T (I / ridge) h, a fresh episode's
    assert b[0, 0] < 0.2  # env 0 has seen x five times this episode


def test_the_inverse_dynamics_encoder_learns_the_action():
    e = _e3b(dim=4, lr=1e-2)
    g = torch.Generator().manual_seed(1)
    obs = torch.randn(64, 4, 4, generator=g)
    actions = torch.randint(0, 3, (64, 4), generator=g)
    nxt = obs.clone()
    nxt[..., 0] += actions.float() - 1.0  # the action moves the first coordinate
    batch = _batch(obs, nxt, actions=actions)
    first = e.update(batch)["e3b/inverse_loss"]
    for _ in range(60):
        last = e.update(batch)["e3b/inverse_loss"]
    assert first > 0.9 and last < 0.3 * first


def test_a_resume_gives_the_same_bonuses():
    batches = random_transitions(4, 8, 3, 4, seed=2)
    assert_bonus_resumes_exactly(lambda seed: _e3b(n=3, seed=seed), batches, split=2)


@pytest.mark.parametrize(("override", "needle"), [
    ("intrinsic.e3b.ridge=0", "'intrinsic.e3b.ridge' must be positive"),
    ("intrinsic.e3b.feature_dim=0", "'intrinsic.e3b.feature_dim' must be positive"),
    ("intrinsic.e3b.lr=-1", "'intrinsic.e3b.lr' must be >= 0"),
])
def test_bad_settings_are_one_clear_error(override, needle):
    assert_one_line_config_error("e3b", override, needle)
