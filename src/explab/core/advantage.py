"""Generalised advantage estimation with terminations and truncations kept apart."""

from __future__ import annotations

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
    done = torch.clamp(terminated + truncated, max=1.0)
    advantages = torch.zeros_like(values)
    next_adv = torch.zeros_like(last_value)
    for t in reversed(range(T)):
        next_v = last_value if t == T - 1 else values[t + 1]
        bootstrap = (1.0 - done[t]) * next_v + truncated[t] * (1.0 - terminated[t]) * final_values[t]
        delta = rewards[t] + gamma * bootstrap - values[t]
        next_adv = delta + gamma * lam * (1.0 - done[t]) * next_adv
        advantages[t] = next_adv
    return advantages, advantages + values
