"""Generalised advantage estimation with terminations and truncations kept apart."""

from __future__ import annotations

import numpy as np
import torch


def gae(
    rewards: torch.Tensor,
    values: torch.Tensor,
    last_value: torch.Tensor,
    terminated: torch.Tensor,
    truncated: torch.Tensor,
    final_values: torch.Tensor,
    gamma: float,
    lam: float,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Advantages and returns for a ``[T, N]`` rollout.

    ``values[t]`` is V(s_t); ``last_value`` is V of the observation after the last step. When an
    episode ends at step t the next stored observation belongs to a new episode, so the chain is
    cut there. A termination bootstraps nothing; a truncation bootstraps from
    ``final_values[t]``, the value of the true last observation, because the episode could have
    gone on.
    """
    T = rewards.shape[0]
    terminated = terminated.to(values.dtype)
    truncated = truncated.to(values.dtype)
    not_done = 1.0 - torch.clamp(terminated + truncated, max=1.0)
    next_values = torch.cat([values[1:], last_value.reshape(1, *values.shape[1:])])
    bootstrap = not_done * next_values + truncated * (1.0 - terminated) * final_values
    delta = (rewards + gamma * bootstrap - values).numpy()
    coef = (gamma * lam * not_done).numpy()
    # Only the recursion is sequential; numpy's per-op cost on an [N] row is a fraction of
    # torch's: 0.2 ms instead of 5 ms per stream for 128 x 8 (benchmarks/speed/levers.py).
    advantages = np.empty_like(delta)
    acc = np.zeros_like(delta[0])
    for t in range(T - 1, -1, -1):
        np.multiply(coef[t], acc, out=acc)
        acc += delta[t]
        advantages[t] = acc
    adv = torch.from_numpy(advantages)
    return adv, adv + values
