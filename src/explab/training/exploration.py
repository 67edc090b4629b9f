"""Exploration metrics: when each cell was first visited during training, and how often."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from explab.core.atomic import atomic_write

if TYPE_CHECKING:
    from explab.envs.probe import Probe


class VisitTracker:
    """First-visit steps and visit counts over a ``width x height`` grid (x first, as MiniGrid
    indexes cells). ``reachable`` marks the cells the coverage fraction is taken over."""

    def __init__(self, reachable: np.ndarray) -> None:
        self.reachable = reachable.astype(bool)
        self.first_visit = np.full(reachable.shape, -1, dtype=np.int64)
        self.counts = np.zeros(reachable.shape, dtype=np.int64)

    @classmethod
    def over(cls, probe: Probe) -> VisitTracker:
        """A tracker over ``probe``'s reachable cells (every cell, where it knows none)."""
        reachable = probe.reachable
        return cls(np.ones(probe.shape, bool) if reachable is None else reachable)

    def record(self, positions: np.ndarray, step: int | np.ndarray) -> None:
        """``positions`` is ``[K, 2]`` of (x, y) visited at training step ``step`` (one step,
        or ``[K]`` steps, so that a whole rollout is recorded in one call)."""
        x, y = positions[:, 0], positions[:, 1]
        flat = x * self.counts.shape[1] + y
        self.counts += np.bincount(flat, minlength=self.counts.size).reshape(self.counts.shape)
        first = self.first_visit.reshape(-1)  # a view
        new = first[flat] < 0
        if new.any():
            steps = np.broadcast_to(np.asarray(step, dtype=np.int64), flat.shape)[new]
            cells = flat[new]
            order = np.argsort(steps, kind="stable")  # each new cell takes its earliest step
            cells, idx = np.unique(cells[order], return_index=True)
            first[cells] = steps[order][idx]

    @property
    def coverage(self) -> float:
        n = int(self.reachable.sum())
        return float(((self.first_visit >= 0) & self.reachable).sum() / n) if n else 0.0

    def stats(self) -> dict[str, float]:
        """How evenly the visits spread, beside how far: the entropy of the visit counts
        (nats; log of the reachable cells' number at most) and the share of the 10 most
        visited cells. A bonus that has collapsed onto a few rooms shows in both while the
        coverage, a first-visit count, stays where it was."""
        return visit_stats(self.counts, self.reachable)

    def state_dict(self) -> dict[str, Any]:
        return {"first_visit": self.first_visit.copy(), "counts": self.counts.copy()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.first_visit = state["first_visit"].copy()
        self.counts = state["counts"].copy()

    def save(self, path: str | Path, background: dict[str, Any]) -> None:
        """Arrays plus what they are drawn over (the probe's background: a grid's picture,
        start and goals, or a binned map's extent and axis labels), in one ``.npz``."""

        def write(tmp: str) -> None:
            with open(tmp, "wb") as fh:
                np.savez_compressed(
                    fh,
                    first_visit=self.first_visit,
                    counts=self.counts,
                    reachable=self.reachable,
                    **background,
                )

        atomic_write(path, write)


def visit_stats(counts: np.ndarray, reachable: np.ndarray, top: int = 10) -> dict[str, float]:
    """``explore/entropy``, ``explore/entropy_max`` and ``explore/top10_share`` of a count grid."""
    c = counts.reshape(-1).astype(np.float64)
    total = c.sum()
    out = {"explore/entropy_max": float(np.log(max(1, int(reachable.sum()))))}
    if total <= 0:
        return {**out, "explore/entropy": 0.0, f"explore/top{top}_share": 0.0}
    p = c[c > 0] / total
    out["explore/entropy"] = float(-(p * np.log(p)).sum())
    out[f"explore/top{top}_share"] = float(np.sort(c)[::-1][:top].sum() / total)
    return out
