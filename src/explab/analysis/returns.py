"""Evaluation returns and logged columns read from a study's runs, for the return page
(:mod:`explab.analysis.return_report`): each run's evaluation curve, any column's curve
(over the last N episodes for a training column), when it first reached a threshold, and
where each run stands against its budget."""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from explab.study.archive import archived, seed_dirs, training_time
from explab.study.model import Study
from explab.study.progress import run_progress
from explab.study.status import under_way
from explab.training.metrics import read_csv


@dataclass
class EvalCurve:
    steps: np.ndarray
    returns: np.ndarray
    success: np.ndarray  # nan where the suite defines no success

    def at(self, step: int) -> tuple[float, float]:
        """Return and success of the last evaluation at or before ``step``."""
        idx = np.flatnonzero(self.steps <= step)
        if not len(idx):
            return math.nan, math.nan
        return float(self.returns[idx[-1]]), float(self.success[idx[-1]])


def column_curve(run_dir: Path, column: str, window: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(steps, values) of one logged column, rows without it left out: ``eval/...`` from
    eval.csv, anything else from metrics.csv. ``window`` > 0: a per-episode training mean
    (``train/success``) over the last ``window`` episodes (:func:`episode_window_curve`)."""
    if window > 0:
        steps, values, _ = episode_window_curve(run_dir, column, window)
        return steps, values
    rows = read_csv(run_dir / ("eval.csv" if column.startswith("eval/") else "metrics.csv"))
    pairs = [(r["step"], r[column]) for r in rows
             if math.isfinite(r.get("step", math.nan)) and math.isfinite(r.get(column, math.nan))]
    if not pairs:
        return np.zeros(0), np.zeros(0)
    steps, values = zip(*pairs)
    return np.asarray(steps, np.float64), np.asarray(values, np.float64)


def episode_window_curve(run_dir: Path, column: str, window: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(steps, values, full): ``column``, a mean over the episodes each training row logs
    (``train/episodes`` of them), averaged over the rows that hold the last ``window``
    episodes at each row, each row weighted by its episodes; ``full`` where ``window``
    episodes had ended. A row's value alone can rest on one episode (the short row a
    checkpoint closes), which is noise, not a success ratio."""
    steps, values, full = [], [], []
    kept: deque[tuple[float, float]] = deque()  # (value * episodes, episodes), oldest first
    episodes = 0.0  # theirs: whole numbers, so the running sum is exact
    for r in read_csv(run_dir / "metrics.csv"):
        step, v, n = r.get("step", math.nan), r.get(column, math.nan), r.get("train/episodes", math.nan)
        if not (math.isfinite(step) and math.isfinite(v) and math.isfinite(n) and n > 0):
            continue
        kept.append((v * n, n))
        episodes += n
        while len(kept) > 1 and episodes - kept[0][1] >= window:  # the newer rows still cover it
            episodes -= kept.popleft()[1]
        steps.append(step)
        # summed afresh, not kept running: subtracting old rows leaves a -1e-16 where all are 0
        values.append(math.fsum(w for w, _ in kept) / episodes)
        full.append(episodes >= window)
    return np.asarray(steps, np.float64), np.asarray(values, np.float64), np.asarray(full, bool)


def first_reached(run_dir: Path, column: str, threshold: float, window: int = 0) -> float:
    """The first logged step at which ``column`` is at least ``threshold`` (nan: never);
    with ``window``, its mean over the last ``window`` training episodes, once that many
    have ended."""
    if window > 0:
        steps, values, full = episode_window_curve(run_dir, column, window)
        values = np.where(full, values, -np.inf)
    else:
        steps, values = column_curve(run_dir, column)
    hit = np.flatnonzero(values >= threshold - 1e-9)
    return float(steps[hit[0]]) if len(hit) else math.nan


def eval_curve(run_dir: Path) -> EvalCurve:
    rows = read_csv(run_dir / "eval.csv") if (run_dir / "eval.csv").is_file() else []
    steps, rets, succ = [], [], []
    for row in rows:
        step, ret = row.get("step", math.nan), row.get("eval/return", math.nan)
        if math.isfinite(step) and math.isfinite(ret):
            steps.append(step)
            rets.append(ret)
            succ.append(row.get("eval/success", math.nan))
    return EvalCurve(np.asarray(steps), np.asarray(rets), np.asarray(succ, dtype=np.float64))


@dataclass
class Runs:
    cell_key: str
    dirs: list[Path]
    seeds: list[int]
    curves: list[EvalCurve]


def collect_runs(study: Study, root: str | Path, archive: str | Path | None = None) -> dict[str, Runs]:
    """Every cell with a seed directory that has logged, whatever seeds were run, under
    ``root`` or in ``archive``."""
    roots = [Path(root)] + ([Path(archive)] if archive is not None else [])
    out: dict[str, Runs] = {}
    for key in dict.fromkeys(c.key for c in study.cells()):
        for seed, seed_dir in seed_dirs(Path(study.name) / key, roots):
            runs = out.setdefault(key, Runs(key, [], [], []))
            runs.dirs.append(seed_dir)
            runs.seeds.append(seed)
            runs.curves.append(eval_curve(seed_dir))
    return out


def last_step(run_dir: Path) -> int:
    mark = archived(run_dir)
    return int(mark["step"]) if mark is not None else run_progress(run_dir)


def row_gap(run_dir: Path) -> int:
    """Steps between the training log's last two rows: one update (or a thinned log's row)."""
    steps = column_curve(run_dir, "step")[0]
    return int(steps[-1] - steps[-2]) if len(steps) > 1 else 0


def seeds_under_way(res: Runs, budget: int) -> list[bool]:
    """Per seed: whether it is still under way, short of ``budget`` by a logged row or more."""
    return [under_way(last_step(d), row_gap(d), budget) for d in res.dirs]


def budget_step(run_dir: Path, budget: int) -> int:
    """The step a run is read at for ``budget``: a run ends on a whole number of updates, up
    to one past the budget (1.7M over 320-step updates, EC's counted warm-up), and its last
    evaluation there is the budget's, not the one before it."""
    return budget + row_gap(run_dir)


def training_s_of(run_dir: Path) -> float:
    mark = archived(run_dir)
    return float(mark["training_s"]) if mark is not None else training_time(run_dir)
