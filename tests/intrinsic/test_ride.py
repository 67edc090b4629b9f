"""RIDE: the impact on ICM's features over the square root of the episodic count (per env,
reset at episode starts), ICM's training with RIDE's loss weights, an exact resume and the
section's errors."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from helpers import assert_bonus_resumes_exactly, assert_one_line_config_error, random_transitions

from explab.core.rollout import Transitions
from explab.intrinsic.ride import RIDE, RIDEConfig

VEC = gym.spaces.Box(-10.0, 10.0, (4,), np.float32)
ACT = gym.spaces.Discrete(3)


def _ride(n: int = 1, seed: int = 0, **kw) -> RIDE:
    torch.manual_seed(seed)
    kw = {"feature_dim": 8, "encoder_hidden": [16], "hidden": [16], **kw}
    return RIDE(VEC, ACT, n, RIDEConfig(**kw))


def _batch(obs: torch.Tensor, nxt: torch.Tensor, starts: torch.Tensor | None = None,
           actions: torch.Tensor | None = None) -> Transitions:
    starts = torch.zeros(obs.shape[:2]) if starts is None else starts
    actions = torch.zeros(obs.shape[:2], dtype=torch.long) if actions is None else actions
    return Transitions.from_next_obs(obs, nxt, episode_starts=starts, actions=actions)


def _back_and_forth(n: int = 1) -> tuple[torch.Tensor, torch.Tensor]:
    """Two points, a and b, visited a b a b a b ... (the episode opens at a)."""
    g = torch.Generator().manual_seed(0)
    ab = torch.randn(2, 4, generator=g) * 3
    path = ab[torch.arange(7) % 2][:, None].repeat(1, n, 1)
    return path[:-1], path[1:]


def test_the_bonus_is_the_impact_over_the_root_of_the_episodic_count():
    r = _ride()
    obs, nxt = _back_and_forth()
    b = r.compute(_batch(obs, nxt))[:, 0]
    phi = r.net.encoder(torch.cat([obs[:, 0], nxt[:, 0]]))
    impact = (phi[6:] - phi[:6]).norm(dim=1)
    # successors b a b a b a: b's count 1, 2, 3; a's 2, 3, 4 (the opening a counted)
    n = torch.tensor([1.0, 2.0, 2.0, 3.0, 3.0, 4.0])
    torch.testing.assert_close(b, (impact / n.sqrt()).detach())
    assert (b[2:] < b[:-2]).all()  # dithering between two states pays less and less


def test_an_episode_start_resets_that_envs_count_only():
    r = _ride(n=2)
    obs, nxt = _back_and_forth(n=2)
    r.compute(_batch(obs, nxt))
    starts = torch.zeros(6, 2)
    starts[0, 1] = 1.0
    b = r.compute(_batch(obs, nxt, starts))
    fresh = _ride(n=2).compute(_batch(obs, nxt))
    torch.testing.assert_close(b[:, 1], fresh[:, 1])  # env 1's new episode: counts from 1
    assert (b[:, 0] < fresh[:, 0]).all()  # env 0 goes on counting


def test_the_losses_train_the_features_with_rides_weights():
    assert RIDEConfig().beta == pytest.approx(10 / 11) and RIDEConfig().forward_trains_encoder
    r = _ride(n=4, lr=1e-2)
    g = torch.Generator().manual_seed(1)
    obs = torch.randn(32, 4, 4, generator=g)
    actions = torch.randint(0, 3, (32, 4), generator=g)
    nxt = obs.clone()
    nxt[..., 0] += actions.float() - 1.0
    batch = _batch(obs, nxt, actions=actions)
    first = r.score(batch)[1]
    for _ in range(40):
        last = r.score(batch)[1]
    assert last["icm/inverse_loss"] < 0.5 * first["icm/inverse_loss"]


def test_a_resume_gives_the_same_bonuses():
    batches = random_transitions(4, 8, 3, 4, seed=2)
    assert_bonus_resumes_exactly(lambda seed: _ride(n=3, seed=seed), batches, split=2)


@pytest.mark.parametrize(("override", "needle"), [
    ("intrinsic.ride.bits=0", "'intrinsic.ride.bits' must lie in [1, 64]"),
    ("intrinsic.ride.beta=2", "'intrinsic.ride.beta'"),  # ICM's keys, RIDE's name
    ("intrinsic.ride.epochs=0", "'intrinsic.ride.epochs' must be positive"),
])
def test_bad_settings_are_one_clear_error(override, needle):
    assert_one_line_config_error("ride", override, needle)
