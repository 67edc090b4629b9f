"""Episode bookkeeping shared by training and evaluation: returns, lengths and success.

Success is what the suite says it is: ``info["final_info"]["is_success"]`` at an episode's
end. Where a suite declares none (most ``gym:`` ids), success is not reported rather than
guessed from the reward.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np


class Episode(NamedTuple):
    env: int
    ret: float
    length: int
    success: float | None


class EpisodeStats:
    def __init__(self, num_envs: int) -> None:
        self.ret = np.zeros(num_envs)
        self.length = np.zeros(num_envs, dtype=np.int64)

    def step(self, reward: np.ndarray, term: np.ndarray, trunc: np.ndarray, info: dict[str, Any]) -> list[Episode]:
        """Account one vector step; the episodes that ended in it."""
        self.ret += reward
        self.length += 1
        done = term | trunc
        if not done.any():
            return []
        final = info.get("final_info", {})
        flags, has = final.get("is_success"), final.get("_is_success")
        out = []
        for i in np.flatnonzero(done):
            known = flags is not None and (has is None or bool(has[i]))
            out.append(Episode(int(i), float(self.ret[i]), int(self.length[i]),
                               float(flags[i]) if known else None))
        self.ret[done] = 0.0
        self.length[done] = 0
        return out

    def reset(self) -> None:
        self.ret[:] = 0.0
        self.length[:] = 0

    def state_dict(self) -> dict[str, Any]:
        return {"ret": self.ret.copy(), "length": self.length.copy()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.ret, self.length = state["ret"].copy(), state["length"].copy()

