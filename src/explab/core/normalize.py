"""Running statistics for observation and reward normalisation."""

from __future__ import annotations

from typing import Any

import torch


class RunningMeanStd:
    """Mean and variance over every sample seen, merged batch by batch (Chan et al.)."""

    def __init__(self, shape: tuple[int, ...] = (), epsilon: float = 1e-4) -> None:
        self.mean = torch.zeros(shape, dtype=torch.float64)
        self.var = torch.ones(shape, dtype=torch.float64)
        self.count = epsilon

    def update(self, x: torch.Tensor) -> None:
        """``x`` has a leading batch dimension."""
        x = x.reshape(-1, *self.mean.shape).to(torch.float64)
        batch_count = x.shape[0]
        if batch_count == 0:
            return
        batch_mean = x.mean(dim=0)
        batch_var = x.var(dim=0, unbiased=False)
        delta = batch_mean - self.mean
        total = self.count + batch_count
        self.mean = self.mean + delta * batch_count / total
        m2 = self.var * self.count + batch_var * batch_count + delta**2 * self.count * batch_count / total
        self.var = m2 / total
        self.count = total

    @property
    def std(self) -> torch.Tensor:
        return torch.sqrt(self.var)

    def normalize(self, x: torch.Tensor, clip: float | None = None, eps: float = 1e-8) -> torch.Tensor:
        out = (x.float() - self.mean.float()) / torch.sqrt(self.var.float() + eps)
        return out.clamp(-clip, clip) if clip is not None else out

    def state_dict(self) -> dict[str, Any]:
        return {"mean": self.mean.clone(), "var": self.var.clone(), "count": self.count}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.mean, self.var, self.count = state["mean"].clone(), state["var"].clone(), state["count"]


class DiscountedReturnNormalizer:
    """Scales a reward stream by the running std of its discounted return.

    The return is accumulated through time for each environment separately
    (``R_t = gamma * R_{t-1} + r_t``) and never reset at episode ends, as Burda et al. (2018) do
    for the non-episodic intrinsic reward. Iterating over the wrong axis mixes environments
    (CleanRL issue 360); here the loop runs over the time axis of a ``[T, N]`` batch.
    """

    def __init__(self, num_envs: int, gamma: float) -> None:
        self.gamma = gamma
        self.returns = torch.zeros(num_envs, dtype=torch.float64)
        self.rms = RunningMeanStd(())

    def __call__(self, rewards: torch.Tensor, valid: torch.Tensor | None = None,
                 dones: torch.Tensor | None = None, clip: float | None = None) -> torch.Tensor:
        """Update the statistics with ``rewards`` [T, N] and return them normalised. Where
        ``valid`` is 0 there is no reward: it counts as 0 and stays out of the statistics.
        ``dones`` [T, N] makes the return episodic: it restarts after each episode's last
        step (an extrinsic reward, as Gymnasium's ``NormalizeReward`` and SB3's
        ``VecNormalize`` do); ``clip`` bounds the scaled rewards (SB3: 10), which matters
        while the statistics have seen little."""
        if valid is not None:
            rewards = rewards * valid
        discounted = torch.empty(rewards.shape, dtype=torch.float64)
        running = self.returns
        for t in range(rewards.shape[0]):
            running = running * self.gamma + rewards[t].to(torch.float64)
            discounted[t] = running
            if dones is not None:
                running = running * (1.0 - dones[t].to(torch.float64))
        self.returns = running
        self.rms.update(discounted.reshape(-1) if valid is None else discounted[valid.bool()])
        out = (rewards / self.scale).to(rewards.dtype)
        return out if clip is None else out.clamp(-clip, clip)

    @property
    def scale(self) -> torch.Tensor:
        """What the rewards are divided by: the return's running std (float64)."""
        return torch.sqrt(self.rms.var + 1e-8)

    def state_dict(self) -> dict[str, Any]:
        return {"returns": self.returns.clone(), "rms": self.rms.state_dict()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.returns = state["returns"].clone()
        self.rms.load_state_dict(state["rms"])
