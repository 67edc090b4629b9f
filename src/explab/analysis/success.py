"""Success ratios read from a study's runs, for its page (:mod:`explab.analysis.report`).

The success ratio of a run at a step is the share of successful training episodes among the
last ``window`` episodes that ended by then (fewer at the very start), read from the
``train/success`` and ``train/episodes`` columns each update logs (an episode without a
reported success is a failure once the env has reported one). That is the navigation
success ratio the papers plot during training; the evaluator's greedy episodes are separate
(``eval.csv``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from explab.study.archive import seed_dirs
from explab.study.model import Study
from explab.study.status import under_way
from explab.training.metrics import read_csv


@dataclass
class Curve:
    steps: np.ndarray  # update ends
    ratio: np.ndarray  # success ratio over the last ``window`` episodes (nan before any)
    full: np.ndarray  # whether ``window`` episodes had ended by then
    wall_s: float  # training time logged, seconds
    episodes: np.ndarray | None = None  # episodes ended by then
    coverage: np.ndarray | None = None  # share of the probe's reachable cells visited

    @property
    def last_step(self) -> int:
        return int(self.steps[-1]) if len(self.steps) else 0

    def under_way(self, step: int) -> bool:
        """Short of ``step`` by a whole update or more (:func:`explab.study.status.under_way`)."""
        gap = int(self.steps[-1] - self.steps[-2]) if len(self.steps) > 1 else 0
        return under_way(self.last_step, gap, step)

    def covers(self, step: int) -> bool:
        """Whether the run trained up to ``step`` (the trainer rounds its updates up, so a
        finished run does; an older one, rounded down, is short of it)."""
        return self.last_step >= step


def success_curve(run_dir: str | Path, window: int = 100) -> Curve:
    rows = read_csv(Path(run_dir) / "metrics.csv")
    steps, eps, wins, cover, wall = [], [], [], [], 0.0
    prev = 0.0
    # Once the env has reported success in the run, an episode without it is a failure (as
    # the trainer counts them): rows logged before the first report count as failures too.
    seen = any(math.isfinite(row.get("train/success", math.nan)) for row in rows)
    for row in rows:
        step = row.get("step", math.nan)
        if not math.isfinite(step):
            continue
        sps = row.get("train/steps_per_s", math.nan)
        if math.isfinite(sps) and sps > 0:
            wall += (step - prev) / sps
        prev = step
        n = row.get("train/episodes", math.nan)
        s = row.get("train/success", math.nan)
        ok = math.isfinite(n) and n > 0 and (math.isfinite(s) or seen)
        steps.append(step)
        cover.append(row.get("explore/coverage", math.nan))
        eps.append(n if ok else 0.0)
        wins.append(s * n if ok and math.isfinite(s) else 0.0)
    steps_a = np.asarray(steps, dtype=np.float64)
    ratio = np.full(len(steps), np.nan)
    full = np.zeros(len(steps), dtype=bool)
    ended = np.zeros(len(steps), dtype=np.int64)
    # Per-episode outcomes, oldest first, so that the window holds exactly ``window`` episodes.
    outcomes: list[float] = []
    for i, (n, w) in enumerate(zip(eps, wins)):
        k = round(n)
        if k:  # an update's episodes in one block: their order within it is not logged
            wins_here = round(w)
            outcomes += [1.0] * wins_here + [0.0] * (k - wins_here)
        ended[i] = len(outcomes)
        if outcomes:
            tail = outcomes[-window:]
            ratio[i] = float(np.mean(tail))
            full[i] = len(outcomes) >= window
    return Curve(steps_a, ratio, full, wall, ended, np.asarray(cover, dtype=np.float64))


def steps_to_full_success(curve: Curve, level: float = 1.0) -> int | None:
    """The first step at which a full window of episodes was all successes."""
    hit = np.flatnonzero(curve.full & (curve.ratio >= level - 1e-9))
    return int(curve.steps[hit[0]]) if len(hit) else None


def ratio_at(curve: Curve, step: int) -> float:
    return _value_at(curve, curve.ratio, step)


def _value_at(curve: Curve, values: np.ndarray | None, step: int) -> float:
    idx = np.flatnonzero(curve.steps <= step)
    if values is None or not len(idx):
        return math.nan
    return float(values[idx[-1]])


@dataclass
class CellResult:
    curves: list[Curve]
    seeds: list[int]
    dirs: list[Path] = field(default_factory=list)

    def at(self, step: int) -> tuple[float, float]:
        vals = [v for v in (ratio_at(c, step) for c in self.curves) if math.isfinite(v)]
        if not vals:
            return math.nan, math.nan
        return float(np.mean(vals)), float(np.std(vals))

    def lowest_seed(self) -> tuple[int, Path]:
        """The lowest seed and its run: the one a page's maps and diagnostics show."""
        seed = min(self.seeds)
        return seed, self.dirs[self.seeds.index(seed)]

    def coverage_at(self, step: int) -> tuple[float, float]:
        """Over the seeds that trained to ``step`` (a run still short of it would be read
        at an earlier step)."""
        vals = [v for v in (_value_at(c, c.coverage, step) for c in self.curves if c.covers(step))
                if math.isfinite(v)]
        if not vals:
            return math.nan, math.nan
        return float(np.mean(vals)), float(np.std(vals))

    def window_full(self, step: int) -> bool:
        """Whether every seed had a full window of episodes by ``step``."""
        for c in self.curves:
            idx = np.flatnonzero(c.steps <= step)
            if not len(idx) or not c.full[idx[-1]]:
                return False
        return True

    def split(self, step: int) -> tuple[list[Curve], list[Curve]]:
        """The seeds' curves that trained to ``step``, and those still under way: a page
        written while a sweep runs must not average a finished seed's end with another's
        middle."""
        return ([c for c in self.curves if not c.under_way(step)],
                [c for c in self.curves if c.under_way(step)])

    @property
    def reached(self) -> int:
        return min(c.last_step for c in self.curves) if self.curves else 0


def collect(study: Study, root: str | Path, window: int = 100,
            archive: str | Path | None = None) -> dict[str, CellResult]:
    """Every cell with at least one seed that has logged, keyed ``group/method``: whatever
    seeds were run, under ``root`` or in ``archive``, not only the study's default ones."""
    roots = [Path(root)] + ([Path(archive)] if archive is not None else [])
    results: dict[str, CellResult] = {}
    for key in dict.fromkeys(cell.key for cell in study.cells()):
        for seed, seed_dir in seed_dirs(Path(study.name) / key, roots):
            curve = success_curve(seed_dir, window)
            if len(curve.steps):
                res = results.setdefault(key, CellResult([], []))
                res.curves.append(curve)
                res.seeds.append(seed)
                res.dirs.append(seed_dir)
    return results
