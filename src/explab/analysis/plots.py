"""Figures from run directories: learning curves across seeds and first-visit heatmaps.

Everything is drawn on a bare ``matplotlib.figure.Figure`` with the Agg canvas, so plotting
works headless and never touches pyplot's global state or the user's backend choice.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from explab.errors import ExplabError
from explab.training.metrics import read_csv

DPI = 120
_RUN_FILES = ("eval.csv", "metrics.csv", "config.yaml")
_VISITS = Path("exploration") / "visits.npz"
_VISIT_KEYS = ("first_visit", "reachable", "image", "start", "goals")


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
    """Group seed directories by run name, so curves can average over seeds.

    Each entry may be a seed directory (holding eval.csv / metrics.csv / config.yaml), a run's
    directory holding ``seed_*`` subdirectories, or a run root holding several such runs. A
    seed directory's group is its parent's name (the ``name=`` it was trained under); a run
    directory not called ``seed_*`` is its own group. Order of first appearance is kept and a
    directory given twice counts once. Runs from different places that share a name are told
    apart by their parent's name too, so unrelated experiments are never averaged together.
    """
    by_parent: dict[Path, list[Path]] = {}
    seen: set[Path] = set()

    def add(seed_dir: Path) -> None:
        resolved = seed_dir.resolve()
        if resolved in seen:
            return
        seen.add(resolved)
        parent = resolved.parent if seed_dir.name.startswith("seed_") else resolved
        by_parent.setdefault(parent, []).append(seed_dir)

    for raw in run_dirs:
        path = Path(raw)
        if not path.is_dir():
            raise ExplabError(f"'{path}' is not a directory. Pass run directories such as "
                              f"runs/<name> or runs/<name>/seed_0")
        if _is_run_dir(path):
            add(path)
            continue
        seeds = _seed_dirs(path)
        if not seeds:  # maybe a run root: runs/<name>/seed_*
            for child in sorted(p for p in path.iterdir() if p.is_dir()):
                seeds += _seed_dirs(child)
        if not seeds:
            raise ExplabError(f"'{path}' holds no runs: no eval.csv/metrics.csv in it and no "
                              f"seed_* directories below it")
        for seed in seeds:
            add(seed)

    names = [p.name for p in by_parent]
    groups: dict[str, list[Path]] = {}
    for parent, seeds in by_parent.items():
        label = parent.name if names.count(parent.name) == 1 else f"{parent.parent.name}/{parent.name}"
        groups[label] = seeds
    return groups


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
                          f"averaged; plot them as separate runs")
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
                          marker="o" if len(steps) == 1 else None)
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


# ---------------------------------------------------------------------------------------------
# first-visit heatmaps


def _load_visits(run_dir: Path) -> dict[str, np.ndarray]:
    path = run_dir / _VISITS
    if not path.is_file():
        raise ExplabError(f"'{run_dir}' has no {_VISITS.as_posix()}. It is written at each "
                          f"checkpoint and at the end of training; is this a run directory "
                          f"(runs/<name>/seed_<k>) whose run has saved at least once?")
    try:
        with np.load(path) as data:
            visits = {k: data[k] for k in data.files}
    except Exception as exc:  # truncated or not an npz at all
        raise ExplabError(f"'{path}' cannot be read ({exc}); it may be corrupt") from exc
    missing = [k for k in _VISIT_KEYS if k not in visits]
    if missing:
        raise ExplabError(f"'{path}' lacks {', '.join(missing)}; it was not written by this "
                          f"version of explab")
    return visits


def _default_title(run_dir: Path) -> str:
    run_dir = run_dir.resolve()
    return f"{run_dir.parent.name} / {run_dir.name}" if run_dir.name.startswith("seed_") else run_dir.name


def plot_heatmap(run_dir: str | Path, out: str | Path, title: str | None = None) -> Path:
    """When the agent first reached each cell, over the grid's own rendering: shows how
    exploration spread out from the start (red outline) towards the goal(s) (green outline).
    Unvisited cells stay as plain rendering; the title gives the coverage of reachable cells."""
    run_dir, out = Path(run_dir), Path(out)
    v = _load_visits(run_dir)
    first_visit = np.asarray(v["first_visit"])  # [W, H], x first
    reachable = np.asarray(v["reachable"], dtype=bool)
    width, height = first_visit.shape
    visited = first_visit >= 0
    n_reach = int(reachable.sum())
    n_cov = int((visited & reachable).sum())
    coverage = n_cov / n_reach if n_reach else 0.0

    fig = Figure(figsize=(5.6, 4.8))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    # One data unit per cell: cell (x, y) spans [x, x+1] x [y, y+1], y growing downwards.
    extent = (0.0, float(width), float(height), 0.0)
    ax.imshow(np.asarray(v["image"]), extent=extent, interpolation="nearest")
    overlay = np.ma.masked_where(~visited.T, first_visit.T.astype(np.float64))  # rows = y
    vmax = float(first_visit.max()) if visited.any() else 1.0
    im = ax.imshow(overlay, extent=extent, interpolation="nearest", cmap="viridis", alpha=0.7,
                   vmin=0.0, vmax=max(vmax, 1.0))
    colorbar_im = im

    def outline(x: float, y: float, colour: str) -> None:
        ax.add_patch(Rectangle((x + 0.06, y + 0.06), 0.88, 0.88, fill=False, edgecolor=colour,
                               linewidth=3))

    for gx, gy in np.asarray(v["goals"], dtype=np.int64).reshape(-1, 2):
        outline(gx, gy, "limegreen")
    sx, sy = np.asarray(v["start"], dtype=np.int64).reshape(2)
    outline(sx, sy, "red")

    # Zoom on the reachable part plus its surrounding walls: MultiRoom layouts fill only a
    # corner of their 25 x 25 grid.
    xs, ys = np.nonzero(reachable | visited)
    if len(xs):
        x0, x1 = max(int(xs.min()) - 1, 0), min(int(xs.max()) + 2, width)
        y0, y1 = max(int(ys.min()) - 1, 0), min(int(ys.max()) + 2, height)
    else:
        x0, x1, y0, y1 = 0, width, 0, height
    ax.set_xlim(x0, x1)
    ax.set_ylim(y1, y0)
    from mpl_toolkits.axes_grid1 import make_axes_locatable

    cax = make_axes_locatable(ax).append_axes("right", size="4%", pad=0.08)
    cbar = fig.colorbar(colorbar_im, cax=cax)  # as tall as the (cropped) grid
    cbar.set_label("training step of first visit")
    ax.set_xticks([])
    ax.set_yticks([])
    head = title if title is not None else _default_title(run_dir)
    ax.set_title(f"{head}\ncoverage {coverage:.1%} ({n_cov}/{n_reach} reachable cells)")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=DPI, bbox_inches="tight")
    return out


def plot_heatmaps(run_dirs: Iterable[str | Path], out_dir: str | Path) -> list[Path]:
    """A heatmap per seed directory found in ``run_dirs`` (see ``group_runs``), named
    ``<name>_<seed>_heatmap.png`` in ``out_dir``. Returns the written paths in order."""
    out_dir = Path(out_dir)
    written = []
    for label, seeds in group_runs(run_dirs).items():
        stem = re.sub(r"[^\w.-]+", "_", label)
        for seed in seeds:
            name = f"{stem}_{seed.name}" if seed.name.startswith("seed_") else stem
            written.append(plot_heatmap(seed, out_dir / f"{name}_heatmap.png"))
    return written
