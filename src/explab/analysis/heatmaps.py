"""First-visit and visit-count heatmaps from a run's ``exploration/visits.npz``: over a
MiniGrid layout, or over binned continuous axes (a 3-D world's floor, a state space), one run
or averaged over seeds.

Drawn on a bare ``matplotlib.figure.Figure`` with the Agg canvas, as every figure here, so
they work headless and never touch pyplot's global state.
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from pathlib import Path
from typing import Any, Literal, get_args

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import LogNorm
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from explab.analysis.plots import DPI, group_runs
from explab.config import load_yaml
from explab.errors import ExplabError
from explab.study.archive import MARK

_VISITS = Path("exploration") / "visits.npz"
_GRID_KEYS = ("first_visit", "reachable", "image", "start", "goals")  # a MiniGrid layout
_BINNED_KEYS = ("first_visit", "reachable", "extent", "labels")  # binned continuous axes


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
