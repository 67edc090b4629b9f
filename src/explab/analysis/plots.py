"""Figures from run directories: learning curves across seeds, first-visit and visit-count
heatmaps.

Everything is drawn on a bare ``matplotlib.figure.Figure`` with the Agg canvas, so plotting
works headless and never touches pyplot's global state or the user's backend choice.
"""

from __future__ import annotations

import math
import re
from collections import Counter
from collections.abc import Iterable
from pathlib import Path
from typing import Any, Literal, get_args

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import LogNorm
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from explab.config import load_yaml
from explab.errors import ExplabError
from explab.study.archive import MARK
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


# heatmaps: first-visit steps and visit counts, over a MiniGrid layout or binned axes

HeatmapKind = Literal["first_visit", "counts"]
_KINDS: tuple[str, ...] = get_args(HeatmapKind)


def _load_visits(run_dir: Path, kind: str = "first_visit") -> dict[str, Any]:
    """The arrays of ``visits.npz``, checked for one of the two layouts it comes in.

    A MiniGrid file holds ``image`` (the top-down rendering), ``start`` and ``goals``; a file
    from a binned probe (e.g. MountainCar's position x velocity) holds ``extent``
    ([xmin, xmax, ymin, ymax]) and ``labels`` ([xlabel, ylabel]) instead, and a binned map
    of a 3-D world's floor (ViZDoom's) adds a ``plan`` picture and ``spawns`` and ``goals``
    (see :func:`_check_plan`). All hold ``first_visit``, ``counts`` and ``reachable`` indexed
    [x, y]."""
    if kind not in _KINDS:
        raise ExplabError(f"heatmap kind '{kind}' is not one of {', '.join(_KINDS)}")
    path = run_dir / _VISITS
    if not path.is_file():
        raise ExplabError(_no_visits(run_dir))
    try:
        with np.load(path) as data:
            visits = {k: data[k] for k in data.files}
    except Exception as exc:  # truncated, not an npz at all, or pickled objects inside
        raise ExplabError(f"'{path}' cannot be read ({exc}); it may be corrupt") from exc
    if "image" in visits:
        needed = _GRID_KEYS
    elif "extent" in visits:
        needed = _BINNED_KEYS
    else:
        raise ExplabError(f"'{path}' has neither 'image' (a MiniGrid layout) nor 'extent' (the "
                          f"axes of a binned map), so there is nothing to draw the map over; it "
                          f"was not written by this version of explab")
    needed = needed + (("counts",) if kind == "counts" else ())
    missing = [k for k in needed if k not in visits]
    if missing:
        raise ExplabError(f"'{path}' lacks {', '.join(missing)}; it was not written by this "
                          f"version of explab")
    shape = np.shape(visits["first_visit"])
    for key in ("first_visit", "reachable", "counts"):
        if key in visits and (np.ndim(visits[key]) != 2 or np.shape(visits[key]) != shape):
            raise ExplabError(f"'{path}': '{key}' has shape {np.shape(visits[key])}, but a 2-D "
                              f"array shaped like first_visit {shape} is needed")
    if "extent" in visits:
        visits["extent"] = _check_extent(path, visits["extent"])
        visits["labels"] = _check_labels(path, visits["labels"])
        _check_plan(path, visits)
    return visits


def _no_visits(run_dir: Path) -> str:
    """Why a run directory has no visits file: a run that has saved (a checkpoint, or an
    archived copy) would have one, had its env an exploration probe to record."""
    saved = (run_dir / "checkpoints" / "latest.pt").is_file() or (run_dir / MARK).is_file()
    if not saved:
        return (f"'{run_dir}' has no {_VISITS.as_posix()}. It is written at each checkpoint and "
                "at the end of training; is this a run directory (runs/<name>/seed_<k>) whose run "
                "has saved at least once?")
    try:
        env = f"'{load_yaml(run_dir / 'config.yaml')['env']['id']}'"
    except Exception:  # noqa: BLE001  (an unreadable config: the env is then unnamed)
        env = "its env"
    return (f"'{run_dir}' has no exploration map: {env} has no exploration probe, so the run "
            "recorded no visits. Leave --heatmaps out for it (MiniGrid, ViZDoom, the arm and the "
            "gym: ids with a declared probe have maps)")


def _check_plan(path: Path, visits: dict[str, Any]) -> None:
    """A binned file may carry a floor plan to draw under the map (``plan``: an [H, W] or
    [H, W, 3|4] picture over ``extent``, top row at ymax) and ``spawns`` / ``goals`` as
    [K, 2] points in the axes' units."""
    if "plan" in visits:
        plan = np.asarray(visits["plan"])
        if not (plan.ndim == 2 or (plan.ndim == 3 and plan.shape[2] in (3, 4))) or plan.size == 0:
            raise ExplabError(f"'{path}': 'plan' must be an [H, W] or [H, W, 3|4] image, got "
                              f"shape {plan.shape}")
    for key in ("spawns", "goals"):
        if key in visits:
            points = np.asarray(visits[key])
            if points.ndim != 2 or points.shape[1] != 2 or not np.issubdtype(points.dtype, np.number):
                raise ExplabError(f"'{path}': '{key}' must be [K, 2] points, got shape {points.shape}")


def _check_extent(path: Path, extent: np.ndarray) -> np.ndarray:
    try:
        ext = np.asarray(extent, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        ext = np.asarray([])
    if ext.shape != (4,) or not np.isfinite(ext).all() or not (ext[0] < ext[1] and ext[2] < ext[3]):
        raise ExplabError(f"'{path}': 'extent' must be 4 finite numbers [xmin, xmax, ymin, ymax] "
                          f"with xmin < xmax and ymin < ymax, got {np.asarray(extent).tolist()}")
    return ext


def _check_labels(path: Path, labels: np.ndarray) -> list[str]:
    items = np.asarray(labels).reshape(-1).tolist()
    if len(items) != 2:
        raise ExplabError(f"'{path}': 'labels' must be 2 strings [xlabel, ylabel], got {items}")
    return [s.decode() if isinstance(s, bytes) else str(s) for s in items]


def _default_title(run_dir: Path) -> str:
    run_dir = run_dir.resolve()
    return f"{run_dir.parent.name} / {run_dir.name}" if run_dir.name.startswith("seed_") else run_dir.name


def _overlay(v: dict[str, Any], kind: str) -> tuple[np.ma.MaskedArray, dict[str, Any], str]:
    """The values to colour (rows = y, cells never visited masked), the imshow colour
    arguments and the colour bar's label. Counts span orders of magnitude (the start cell
    is visited thousands of times, the far rooms a few), hence the log scale."""
    first_visit = np.asarray(v["first_visit"])
    visited = first_visit >= 0
    if kind == "first_visit":
        vmax = float(first_visit.max()) if visited.any() else 1.0
        values = np.ma.masked_where(~visited.T, first_visit.T.astype(np.float64))
        return values, {"vmin": 0.0, "vmax": max(vmax, 1.0)}, "training step of first visit"
    counts = np.asarray(v["counts"])
    seen = counts > 0
    vmax = float(counts.max()) if seen.any() else 1.0
    values = np.ma.masked_where(~seen.T, counts.T.astype(np.float64))
    return values, {"norm": LogNorm(vmin=1.0, vmax=max(vmax, 2.0))}, "visits (log scale)"


def _coverage_line(v: dict[str, Any], what: str) -> str:
    visited = np.asarray(v["first_visit"]) >= 0
    reachable = np.asarray(v["reachable"], dtype=bool)
    n_reach = int(reachable.sum())
    n_cov = int((visited & reachable).sum())
    coverage = n_cov / n_reach if n_reach else 0.0
    return f"coverage {coverage:.1%} ({n_cov}/{n_reach} reachable {what})"


def _add_colorbar(fig: Figure, ax: Any, im: Any, label: str) -> None:
    from mpl_toolkits.axes_grid1 import make_axes_locatable

    cax = make_axes_locatable(ax).append_axes("right", size="4%", pad=0.08)
    cbar = fig.colorbar(im, cax=cax)  # as tall as the (cropped) map
    cbar.set_label(label)


def _grid_figure(v: dict[str, Any], head: str, kind: str) -> Figure:
    """A MiniGrid map: the values over the grid's own rendering, start (red outline) and
    goal(s) (green outline), cropped to the reachable part."""
    first_visit = np.asarray(v["first_visit"])  # [W, H], x first
    reachable = np.asarray(v["reachable"], dtype=bool)
    width, height = first_visit.shape
    visited = first_visit >= 0

    fig = Figure(figsize=(5.6, 4.8))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    # One data unit per cell: cell (x, y) spans [x, x+1] x [y, y+1], y growing downwards.
    extent = (0.0, float(width), float(height), 0.0)
    ax.imshow(np.asarray(v["image"]), extent=extent, interpolation="nearest")
    overlay, colour, bar_label = _overlay(v, kind)
    im = ax.imshow(overlay, extent=extent, interpolation="nearest", cmap="viridis", alpha=0.7,
                   **colour)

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
    _add_colorbar(fig, ax, im, bar_label)
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_title(f"{head}\n{_coverage_line(v, 'cells')}")
    fig.tight_layout()
    return fig


def _binned_figure(v: dict[str, Any], head: str, kind: str) -> Figure:
    """A map over binned continuous quantities (bin [i, j] spans the i-th x and j-th y
    interval of ``extent``), y growing upwards as on any plot; unvisited bins stay blank.
    A ``plan`` (a floor plan) is drawn under the bins, to scale, with the ``spawns`` (red
    circles) and ``goals`` (green stars) on top."""
    xmin, xmax, ymin, ymax = (float(e) for e in v["extent"])
    xlabel, ylabel = v["labels"]
    fig = Figure(figsize=(5.6, 4.8))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    overlay, colour, bar_label = _overlay(v, kind)
    plan = v.get("plan")
    if plan is not None:  # a floor plan (a 3-D world's walls) under the cells, to scale
        ax.imshow(np.asarray(plan), extent=(xmin, xmax, ymin, ymax), origin="upper",
                  interpolation="nearest", cmap="gray", vmin=0, vmax=255)
    im = ax.imshow(overlay, extent=(xmin, xmax, ymin, ymax), origin="lower",
                   aspect="auto" if plan is None else "equal", interpolation="nearest",
                   cmap="viridis", alpha=None if plan is None else 0.75, **colour)
    for key, style in (("spawns", {"marker": "o", "facecolors": "none", "edgecolors": "red"}),
                       ("goals", {"marker": "*", "color": "limegreen", "edgecolors": "black"})):
        if key in v:
            points = np.asarray(v[key], dtype=np.float64).reshape(-1, 2)
            ax.scatter(points[:, 0], points[:, 1], s=60, linewidths=1.5, zorder=3, **style)
    ax.set_xlim(xmin, xmax)
    ax.set_ylim(ymin, ymax)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    _add_colorbar(fig, ax, im, bar_label)
    ax.set_title(f"{head}\n{_coverage_line(v, 'bins')}")
    fig.tight_layout()
    return fig


def heatmap_figure(run_dir: str | Path, title: str | None = None,
                   kind: HeatmapKind = "first_visit") -> Figure:
    """The figure ``plot_heatmap`` saves, for callers that want to add to it or inspect it."""
    run_dir = Path(run_dir)
    v = _load_visits(run_dir, kind)
    head = title if title is not None else _default_title(run_dir)
    draw = _grid_figure if "image" in v else _binned_figure
    return draw(v, head, kind)


def plot_heatmap(run_dir: str | Path, out: str | Path, title: str | None = None,
                 kind: HeatmapKind = "first_visit") -> Path:
    """A map of how exploration spread: ``kind='first_visit'`` colours each cell (or bin) by
    the training step it was first reached at, ``kind='counts'`` by how often it was visited
    (log scale). A MiniGrid file is drawn over the grid's own rendering, start outlined red,
    goal(s) green; a binned file (``extent`` and ``labels`` instead of ``image``) over its
    labelled axes, and over its floor plan where it has one. Unvisited cells stay blank; the
    title gives the coverage of reachable cells. Returns ``out``."""
    out = Path(out)
    fig = heatmap_figure(run_dir, title=title, kind=kind)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=DPI, bbox_inches="tight")
    return out


def plot_first_visits_averaged(run_dirs: Iterable[str | Path], out: str | Path, end_step: int,
                               title: str | None = None) -> Path:
    """The first-visit map averaged over runs of one layout (seeds of one agent), a grid's
    cells or a probe's bins: a cell a run never reached counts as reached at ``end_step``,
    the end of training, as the thesis averages its maps (§4.1.2); cells no run reached stay
    blank. Returns ``out``."""
    loaded = [_load_visits(Path(d)) for d in run_dirs]
    if not loaded:
        raise ExplabError("no runs to average a first-visit map over")
    shape = np.shape(loaded[0]["first_visit"])
    for v in loaded[1:]:
        if np.shape(v["first_visit"]) != shape:
            raise ExplabError(f"runs of different layouts cannot be averaged: {shape} and "
                              f"{np.shape(v['first_visit'])}")
    stack = np.stack([np.asarray(v["first_visit"], dtype=np.float64) for v in loaded])
    reached = stack >= 0
    any_run = reached.any(0)
    mean = np.where(reached, stack, float(end_step)).mean(0)
    v = dict(loaded[0])
    v["first_visit"] = np.where(any_run, mean, -1.0)
    v["reachable"] = np.any([np.asarray(x["reachable"], bool) for x in loaded], axis=0)
    draw = _grid_figure if "image" in v else _binned_figure  # a layout, or a probe's bins
    fig = draw(v, title or f"mean of {len(loaded)} runs", "first_visit")
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=DPI, bbox_inches="tight")
    return out


def plot_visit_counts(run_dir: str | Path, out: str | Path, title: str | None = None) -> Path:
    """``plot_heatmap(..., kind='counts')``: how often each cell or bin was visited."""
    return plot_heatmap(run_dir, out, title=title, kind="counts")


def plot_heatmaps(run_dirs: Iterable[str | Path], out_dir: str | Path,
                  kind: HeatmapKind = "first_visit") -> list[Path]:
    """A heatmap per seed directory found in ``run_dirs`` (see ``group_runs``), named
    ``<name>_<seed>_heatmap.png`` (``..._counts.png`` for counts) in ``out_dir``. Returns the
    written paths in order."""
    out_dir = Path(out_dir)
    suffix = "heatmap" if kind == "first_visit" else kind
    written = []
    for label, seeds in group_runs(run_dirs).items():
        for seed in seeds:
            name = label
            if seed.name.startswith("seed_"):  # a lone seed's label may already end in it
                name = label.removesuffix(f"/{seed.name}") + f"/{seed.name}"
            stem = re.sub(r"[^\w.-]+", "_", name)
            written.append(plot_heatmap(seed, out_dir / f"{stem}_{suffix}.png", kind=kind))
    return written
