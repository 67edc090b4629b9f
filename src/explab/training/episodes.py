"""Episode bookkeeping shared by training and evaluation: returns, lengths and success.

Success is what the suite says it is: ``info["final_info"]["is_success"]`` at an episode's
end. Where a suite declares none (most ``gym:`` ids), success is not reported rather than
guessed from the reward. Once an env has reported it in a run, an episode that ends without it
is a failure (:func:`success_means`): a user's env that sets it only at the goal would
otherwise show success 1.0 beside a return near 0. A suite can report more per episode: every ``ep_<name>`` number in
the final info (the arm's balls reached, its collisions) is averaged over the finished
episodes as ``train/<name>`` and ``eval/<name>``, with no code of the suite's in the trainer.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

#: final-info keys with this prefix are per-episode numbers of the suite's own
EXTRA_PREFIX = "ep_"


class Episode(NamedTuple):
    env: int
    ret: float
    length: int
    success: float | None
    extras: dict[str, float]


def extras_means(episodes: Sequence[Episode], prefix: str, taken: Sequence[str] = ()) -> dict[str, float]:
    """``{prefix}/<name>``: the mean of each suite-reported number over the episodes that
    have it (``ep_`` kept in the name where it would clash with one of ``taken``)."""
    out: dict[str, float] = {}
    names = sorted({k for e in episodes for k in e.extras})
    for name in names:
        key = f"{prefix}/{name}"
        if key in taken:
            key = f"{prefix}/{EXTRA_PREFIX}{name}"
        out[key] = float(np.mean([e.extras[name] for e in episodes if name in e.extras]))
    return out


def success_means(episodes: Sequence[Episode], prefix: str, seen: bool = False) -> dict[str, float]:
    """``{prefix}/success``, the share of ``episodes`` that succeeded, and
    ``{prefix}/success_reported``, how many of them reported ``is_success`` at all. Once the
    env has reported it in the run (``seen``, or in these episodes) an episode without it
    counts as a failure; before that the env may define no success, and nothing is given."""
    reported = [e.success for e in episodes if e.success is not None]
    if not episodes or not (seen or reported):
        return {}
    return {f"{prefix}/success": float(sum(reported)) / len(episodes),
            f"{prefix}/success_reported": float(len(reported))}


def reports_success(episodes: Sequence[Episode]) -> bool:
    """Whether any of ``episodes`` reported ``is_success``: from then on the run's env has it."""
    return any(e.success is not None for e in episodes)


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
        extra = [k for k in final if k.startswith(EXTRA_PREFIX)]
        out = []
        for i in np.flatnonzero(done):
            known = flags is not None and (has is None or bool(has[i]))
            extras = {k[len(EXTRA_PREFIX):]: float(final[k][i]) for k in extra
                      if final.get(f"_{k}") is None or bool(final[f"_{k}"][i])}
            out.append(Episode(int(i), float(self.ret[i]), int(self.length[i]),
                               float(flags[i]) if known else None, extras))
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


def episode_row(finished: list[Episode], success_seen: bool = False) -> dict[str, float]:
    """The training row's episode columns: return, success where the suite defines it (every
    episode counted once the env has reported it, ``success_seen``), how many ended, and the
    means of the suite's own per-episode numbers."""
    stats: dict[str, float] = {}
    if finished:
        stats["train/episode_return"] = float(np.mean([e.ret for e in finished]))
        stats.update(success_means(finished, "train", success_seen))
        stats["train/episodes"] = float(len(finished))
        stats.update(extras_means(finished, "train", taken=list(stats)))
    return stats
