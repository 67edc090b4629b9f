"""Where a run's wall time goes: training against evaluation.

A quick version of a study (``--budget-scale``) can spend most of its time evaluating, which
the steps/s column never shows. The clock keeps the run's wall time in :meth:`Trainer.train`
and the part of it spent in evaluations, across resumes, in ``timing.json`` beside the run's
logs (a file of its own: the CSV logs stay comparable row for row between a resumed run and an
unbroken one, which timings never are).
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from explab.core.atomic import atomic_write_text

TIMING = "timing.json"


@dataclass
class Timing:
    """Seconds of wall time in ``train`` and the evaluations' share of them."""

    wall_s: float = 0.0
    evaluation_s: float = 0.0
    evaluations: int = 0

    @property
    def evaluation_share(self) -> float:
        return self.evaluation_s / self.wall_s if self.wall_s > 0 else math.nan

    def summary(self) -> str:
        """Training's wall time and the evaluations' share of it, as the run's log.txt ends."""
        return (f"{self.wall_s / 60:.1f} min of training, {100 * self.evaluation_share:.0f} % "
                f"of it in {self.evaluations} evaluation(s)")


def read_timing(run_dir: str | Path) -> Timing:
    """The run's timing so far; zeros for a run that has none (or an unreadable file: a
    timing is a report, never a reason to stop)."""
    try:
        data = json.loads((Path(run_dir) / TIMING).read_text())
        return Timing(float(data["wall_s"]), float(data["evaluation_s"]), int(data["evaluations"]))
    except (OSError, ValueError, KeyError, TypeError):
        return Timing()


class RunClock:
    """The run's :class:`Timing`, carried on from ``timing.json`` and written back to it."""

    def __init__(self, run_dir: Path, carry: bool = True) -> None:
        self.path = run_dir / TIMING
        self.base = read_timing(run_dir) if carry else Timing()  # a new run starts at zero
        self.evaluation_s = self.base.evaluation_s
        self.evaluations = self.base.evaluations
        self.since: float | None = None  # when the running ``train`` began

    def start(self) -> None:
        self.since = time.perf_counter()

    def stop(self) -> None:
        """Fold the running span into the base, so that a second ``train`` call adds to it."""
        self.base = self.now()
        self.since = None

    def now(self) -> Timing:
        running = time.perf_counter() - self.since if self.since is not None else 0.0
        return Timing(self.base.wall_s + running, self.evaluation_s, self.evaluations)

    @contextmanager
    def evaluation(self) -> Iterator[None]:
        t = time.perf_counter()
        try:
            yield
        finally:
            self.evaluation_s += time.perf_counter() - t
            self.evaluations += 1

    def save(self) -> None:
        t = self.now()
        atomic_write_text(self.path, json.dumps(
            {"wall_s": round(t.wall_s, 3), "evaluation_s": round(t.evaluation_s, 3),
             "evaluations": t.evaluations}) + "\n")
