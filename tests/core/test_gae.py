"""GAE against numbers worked out by hand, with a termination and a truncation."""

from __future__ import annotations

import pytest
import torch

from explab.core.advantage import gae

G, L = 0.9, 0.8
GL = G * L  # 0.72


def _example():
    # Columns are environments. Env 0 terminates at t=1; env 1 is truncated at t=0.
    rewards = torch.tensor([[1.0, 0.0], [2.0, 1.0], [0.5, 0.0]], dtype=torch.float64)
    values = torch.tensor([[0.5, 1.0], [1.0, 0.5], [2.0, 0.25]], dtype=torch.float64)
    last_value = torch.tensor([3.0, 2.0], dtype=torch.float64)
    terminated = torch.tensor([[0, 0], [1, 0], [0, 0]], dtype=torch.float64)
    truncated = torch.tensor([[0, 1], [0, 0], [0, 0]], dtype=torch.float64)
    # Non-zero final values where they must be ignored: env 0 at its termination (t=1) and
    # env 1 at a step that did not end (t=1). Only env 1 at t=0 may use its final value 4.0.
    final_values = torch.tensor([[0.0, 4.0], [7.0, 9.0], [0.0, 0.0]], dtype=torch.float64)
    return rewards, values, last_value, terminated, truncated, final_values


def test_gae_hand_computed_termination_and_truncation():
    rewards, values, last_value, terminated, truncated, final_values = _example()
    adv, ret = gae(rewards, values, last_value, terminated, truncated, final_values, G, L)

    # Env 0 (terminates at t=1):
    #   t=2: delta = 0.5 + 0.9*3.0 - 2.0 = 1.2                 A = 1.2
    #   t=1: terminal, no bootstrap: delta = 2.0 - 1.0 = 1.0    A = 1.0 (chain cut)
    #   t=0: delta = 1.0 + 0.9*1.0 - 0.5 = 1.4                 A = 1.4 + 0.72*1.0 = 2.12
    e0 = [1.0 + 0.9 * 1.0 - 0.5 + GL * (2.0 - 1.0), 2.0 - 1.0, 0.5 + 0.9 * 3.0 - 2.0]
    assert e0 == pytest.approx([2.12, 1.0, 1.2])
    # Env 1 (truncated at t=0, bootstraps from final value 4.0):
    #   t=2: delta = 0.0 + 0.9*2.0 - 0.25 = 1.55               A = 1.55
    #   t=1: delta = 1.0 + 0.9*0.25 - 0.5 = 0.725              A = 0.725 + 0.72*1.55 = 1.841
    #   t=0: truncation: delta = 0.0 + 0.9*4.0 - 1.0 = 2.6     A = 2.6 (chain cut)
    e1 = [0.9 * 4.0 - 1.0, 0.725 + GL * 1.55, 0.9 * 2.0 - 0.25]
    assert e1 == pytest.approx([2.6, 1.841, 1.55])

    expected = torch.tensor([[2.12, 2.6], [1.0, 1.841], [1.2, 1.55]], dtype=torch.float64)
    torch.testing.assert_close(adv, expected, rtol=0, atol=1e-9)
    torch.testing.assert_close(ret, adv + values, rtol=0, atol=1e-12)
    # Returns worked out directly too: A + V.
    torch.testing.assert_close(
        ret,
        torch.tensor([[2.62, 3.6], [2.0, 2.341], [3.2, 1.8]], dtype=torch.float64),
        rtol=0,
        atol=1e-9,
    )


def test_gae_termination_and_truncation_together_is_a_termination():
    # A step flagged both terminated and truncated bootstraps nothing.
    rewards = torch.tensor([[1.0]], dtype=torch.float64)
    values = torch.tensor([[0.5]], dtype=torch.float64)
    adv, _ = gae(
        rewards,
        values,
        torch.tensor([10.0], dtype=torch.float64),
        torch.tensor([[1.0]], dtype=torch.float64),
        torch.tensor([[1.0]], dtype=torch.float64),
        torch.tensor([[5.0]], dtype=torch.float64),
        G,
        L,
    )
    assert adv.item() == pytest.approx(1.0 - 0.5)


def test_gae_without_ends_matches_discounted_td_sum():
    # No episode ends: A_t = sum_k (gamma*lam)^k delta_{t+k}.
    torch.manual_seed(0)
    T, N = 5, 3
    r = torch.randn(T, N, dtype=torch.float64)
    v = torch.randn(T, N, dtype=torch.float64)
    last = torch.randn(N, dtype=torch.float64)
    z = torch.zeros(T, N, dtype=torch.float64)
    adv, ret = gae(r, v, last, z, z, z, G, L)
    nxt = torch.cat([v[1:], last[None]])
    delta = r + G * nxt - v
    for t in range(T):
        exp = sum(GL**k * delta[t + k] for k in range(T - t))
        torch.testing.assert_close(adv[t], exp)
    torch.testing.assert_close(ret, adv + v)


def test_gae_accepts_bool_masks():
    rewards, values, last_value, terminated, truncated, final_values = _example()
    a1, _ = gae(rewards, values, last_value, terminated, truncated, final_values, G, L)
    a2, _ = gae(
        rewards, values, last_value, terminated.bool(), truncated.bool(), final_values, G, L
    )
    torch.testing.assert_close(a1, a2)
