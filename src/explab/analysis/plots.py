"""Learning curves from run directories, averaged across seeds, and what every figure of
explab shares: finding a study's runs (:func:`group_runs`), the resolution and the saving.
The heatmaps are in :mod:`explab.analysis.heatmaps`.

Everything is drawn on a bare ``matplotlib.figure.Figure`` with the Agg canvas, so plotting
works headless and never touches pyplot's global state or the user's backend choice.
"""

from __future__ import annotations

import math
import re
from collections import Counter
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from explab.errors import ExplabError
from explab.training.metrics import read_csv

DPI = 120
_RUN_FILES = ("eval.csv", "metrics.csv", "config.yaml")
_VISITS = Path("exploration") / "visits.npz"
_GRID_KEYS = ("first_visit", "reachable", "image", "start", "goals")  # a MiniGrid layout
_BINNED_KEYS = ("first_visit", "reachable", "extent", "labels")  # binned continuous axes
#: a curve of at most this many points gets a marker at each: a line alone hides a single
#: point and makes a few look like a smooth curve
FEW_POINTS = 12


# ---------------------------------------------------------------------------------------------
# run discovery


def _is_run_dir(path: Path) -> bool:
    return any((path / name).is_file() for name in _RUN_FILES)


def _seed_key(path: Path) -> tuple[int, int, str]:
    """seed_2 before seed_10, whatever the file system's listing order."""
    m = re.fullmatch(r"seed_(\d+)", path.name)
    return (0, int(m.group(1)), "") if m else (1, 0, path.name)


def _seed_dirs(path: Path) -> list[Path]:
    return sorted((p for p in path.glob("seed_*") if p.is_dir() and _is_run_dir(p)), key=_seed_key)


def group_runs(run_dirs: Iterable[str | Path]) -> dict[str, list[Path]]:
    """Group seed directories into curves: the seeds of a run folder are averaged, while a
    seed directory named on its own is a curve of its own.

    Each entry may be a seed directory (holding eval.csv / metrics.csv / config.yaml), a run's
    directory holding ``seed_*`` subdirectories, or a run root holding several such runs.

    * A run folder (``runs/x``), or a run root above it, averages all its seeds, as one curve
      labelled ``x``. A seed directory of that run given as well joins it and counts once.
    * A seed directory (``runs/x/seed_0``) given explicitly, without its run folder, is its
      own curve: seeds the user picked one by one may not even overlap in steps, and picking
      them is how one looks at a single seed. It is labelled ``x`` when it is the only curve of
      run ``x``, else ``x/seed_0``.
    * A run directory not called ``seed_*`` is its own curve.

    Labels are the shortest that tell the curves apart: runs from different places that share
    a name get their parent's name too, so unrelated experiments are never merged. Order of
    first appearance is kept and a directory given twice counts once.
    """
    # (seed_dir, named explicitly) per entry, then which run folders were asked for whole.
    entries: list[tuple[Path, bool]] = []
    averaged: set[Path] = set()
    for raw in run_dirs:
        path = Path(raw)
        if not path.is_dir():
            raise ExplabError(f"'{path}' is not a directory. Pass run directories such as "
                              f"runs/<name> or runs/<name>/seed_0")
        if _is_run_dir(path):
            entries.append((path, True))
            continue
        seeds = _seed_dirs(path)
        if not seeds:  # maybe a run root: runs/<name>/seed_*
            for child in sorted(p for p in path.iterdir() if p.is_dir()):
                seeds += _seed_dirs(child)
        if not seeds:
            raise ExplabError(f"'{path}' holds no runs: no eval.csv/metrics.csv in it and no "
                              f"seed_* directories below it")
        for seed in seeds:
            entries.append((seed, False))
            averaged.add(seed.resolve().parent)

    # key: the resolved folder a curve stands for (a run folder, or one seed directory)
    curves: dict[Path, list[Path]] = {}
    candidates: dict[Path, list[str]] = {}
    seen: set[Path] = set()
    for seed_dir, explicit in entries:
        resolved = seed_dir.resolve()
        if resolved in seen:
            continue
        seen.add(resolved)
        is_seed = seed_dir.name.startswith("seed_")
        parent = resolved.parent if is_seed else resolved
        if is_seed and explicit and parent not in averaged:
            key = resolved
            names = [parent.name, f"{parent.name}/{resolved.name}",
                     f"{parent.parent.name}/{parent.name}/{resolved.name}", str(resolved)]
        else:
            key = parent
            names = [parent.name, f"{parent.parent.name}/{parent.name}", str(parent)]
        curves.setdefault(key, []).append(seed_dir)
        candidates.setdefault(key, names)

    return {label: curves[key] for key, label in _distinct_labels(candidates).items()}


def _distinct_labels(candidates: dict[Path, list[str]]) -> dict[Path, str]:
    """Give each key the first of its candidate labels (shortest first) that no other key
    shares, moving every key of a clash one step longer until none is left; the last
    candidate is a full path, so the loop ends."""
    level = dict.fromkeys(candidates, 0)
    while True:
        labels = {key: names[level[key]] for key, names in candidates.items()}
        counts = Counter(labels.values())
        clashing = [k for k, label in labels.items()
                    if counts[label] > 1 and level[k] < len(candidates[k]) - 1]
        if not clashing:
            return labels
        for key in clashing:
            level[key] += 1


# ---------------------------------------------------------------------------------------------
# learning curves


def _read_metric(run_dir: Path, metric: str) -> tuple[np.ndarray, np.ndarray]:
    """(steps, values) of one metric in one seed, sorted by step, rows without it dropped."""
    csv_name = "eval.csv" if metric.startswith("eval/") else "metrics.csv"
    path = run_dir / csv_name
    if not path.is_file():
        raise ExplabError(f"'{run_dir}' has no {csv_name}, which '{metric}' is read from. Has the "
                          f"run logged anything yet?")
    rows = read_csv(path)
    if not rows:
        raise ExplabError(f"'{path}' has no complete rows yet")
    columns = list(dict.fromkeys(k for row in rows for k in row))
    if metric not in columns:
        available = ", ".join(c for c in columns if c != "step") or "(none)"
        raise ExplabError(f"metric '{metric}' is not in '{path}'. Available columns: {available}")
    if "step" not in columns:
        raise ExplabError(f"'{path}' has no 'step' column")
    pairs = [(r["step"], r[metric]) for r in rows
             if math.isfinite(r.get("step", math.nan)) and math.isfinite(r.get(metric, math.nan))]
    if not pairs:
        raise ExplabError(f"metric '{metric}' in '{path}' has no values yet")
    steps, values = np.asarray(pairs, dtype=np.float64).T
    order = np.argsort(steps, kind="stable")
    return steps[order], values[order]


def _common_grid(series: list[tuple[np.ndarray, np.ndarray]], label: str) -> tuple[np.ndarray, np.ndarray]:
    """Put seeds on one step grid (the union of their steps where they all overlap), so a
    mean and std are taken over like with like; linear interpolation fills seeds' gaps."""
    first = series[0][0]
    if all(len(s) == len(first) and np.array_equal(s, first) for s, _ in series):
        return first, np.stack([v for _, v in series])
    lo = max(s[0] for s, _ in series)
    hi = min(s[-1] for s, _ in series)
    if lo > hi:
        raise ExplabError(f"the seeds of '{label}' cover disjoint step ranges, so they cannot be "
                          f"averaged; to plot them as separate curves, pass their seed "
                          f"directories ({label}/seed_<k>) instead of the run's folder")
    grid = np.unique(np.concatenate([s for s, _ in series]))
    grid = grid[(grid >= lo) & (grid <= hi)]
    return grid, np.stack([np.interp(grid, s, v) for s, v in series])


def plot_curves(
    run_dirs: Iterable[str | Path],
    out: str | Path,
    metric: str = "eval/return",
    title: str | None = None,
) -> Path:
    """One line per run name: the mean over its seeds with a +/- 1 std band (population std),
    the usual way to compare methods whose single seeds are noisy. ``eval/*`` metrics come
    from eval.csv, everything else from metrics.csv. Returns ``out``."""
    groups = group_runs(run_dirs)
    out = Path(out)
    fig = Figure(figsize=(6.4, 4.2))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    for label, seeds in groups.items():
        steps, values = _common_grid([_read_metric(d, metric) for d in seeds], label)
        mean = values.mean(axis=0)
        n = len(seeds)
        (line,) = ax.plot(steps, mean, label=f"{label} ({n} seed{'s' if n != 1 else ''})",
                          marker=curve_marker(len(steps)))
        if n > 1:
            std = values.std(axis=0)
            ax.fill_between(steps, mean - std, mean + std, color=line.get_color(), alpha=0.2,
                            linewidth=0)
    ax.set_xlabel("environment steps")
    ax.set_ylabel(metric)
    ax.set_title(title if title is not None else metric)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=DPI, bbox_inches="tight")
    return out


def curve_marker(points: int) -> str | None:
    """The marker of a curve of ``points`` points: one at each where there are few."""
    return "o" if points <= FEW_POINTS else None


def curve_grid(steps: Iterable[np.ndarray], lo: float, hi: float, n: int = 200) -> np.ndarray:
    """The steps to draw the mean of curves logged at ``steps`` between ``lo`` and ``hi``:
    their own steps where they have few (marked, :func:`curve_marker`), else ``n`` evenly
    spaced ones. An even grid over one logged point is ``n`` copies of it: no line at all."""
    points = np.unique(np.concatenate([np.asarray(s, np.float64).reshape(-1) for s in steps]))
    points = points[(points >= lo) & (points <= hi)]
    if 0 < len(points) <= FEW_POINTS:
        return points
    return np.linspace(lo, hi, n)


# ---------------------------------------------------------------------------------------------
def ratio_panel(ax: Any, title: str, ylabel: str | None, ratio: bool = True) -> None:
    """A study figure's panel of curves against environment steps, the steps as 50k, 1.5M
    (the long numbers overlap on a small panel); ``ylabel`` on the first panel. ``ratio``:
    the curves are in [0, 1], and the axis shows all of it."""
    from matplotlib.ticker import FuncFormatter

    ax.xaxis.set_major_formatter(FuncFormatter(
        lambda x, _: "0" if x == 0 else (f"{x / 1e6:g}M" if abs(x) >= 1e6 else f"{x / 1e3:g}k")))
    ax.set_title(title)
    ax.set_xlabel("environment steps")
    if ratio:
        ax.set_ylim(-0.03, 1.03)
    ax.grid(True, alpha=0.3)
    if ylabel:
        ax.set_ylabel(ylabel)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="best", fontsize="small")


def save_figure(fig: Figure, out: Path, title: str | None = None) -> Path:
    if title is not None:
        fig.suptitle(title)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=DPI, bbox_inches="tight")
    return out
