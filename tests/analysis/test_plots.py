"""Plots from run directories: curves over seeds, first-visit heatmaps, clear errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from matplotlib.image import imread

from explab.analysis import group_runs, plot_curves, plot_heatmap, plot_heatmaps
from explab.analysis.heatmaps import heatmap_figure, plot_visit_counts
from explab.analysis.plots import DPI
from explab.errors import ExplabError

TILE = 8


def write_eval(seed_dir: Path, steps: list[int], returns: list[float]) -> None:
    seed_dir.mkdir(parents=True, exist_ok=True)
    lines = ["step,eval/return,eval/success,eval/length"]
    lines += [f"{s},{r},{float(r > 0.5)},{20 - s // 100}" for s, r in zip(steps, returns)]
    (seed_dir / "eval.csv").write_text("\n".join(lines) + "\n")


def write_visits(seed_dir: Path, w: int = 5, h: int = 5) -> None:
    first = np.full((w, h), -1, dtype=np.int64)
    first[1, 1], first[2, 1], first[3, 1], first[3, 2], first[3, 3] = 0, 64, 128, 512, 1024
    reachable = np.zeros((w, h), dtype=bool)
    reachable[1:-1, 1:-1] = True
    path = seed_dir / "exploration" / "visits.npz"
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(
        path,
        first_visit=first,
        counts=np.maximum(first, 0),
        reachable=reachable,
        image=np.zeros((h * TILE, w * TILE, 3), dtype=np.uint8),
        tile_size=TILE,
        start=np.array([1, 1]),
        goals=np.array([[3, 3]], dtype=np.int64),
    )


@pytest.fixture
def runs(tmp_path: Path) -> Path:
    root = tmp_path / "runs"
    write_eval(root / "demo" / "seed_0", [0, 100, 200, 300], [0.0, 0.2, 0.5, 0.9])
    write_eval(root / "demo" / "seed_1", [0, 150, 300], [0.0, 0.4, 0.7])  # other steps
    write_eval(root / "other" / "seed_0", [0, 100, 200, 300], [0.0, 0.1, 0.1, 0.3])
    write_visits(root / "demo" / "seed_0")
    return root


def assert_png(path: Path, min_wh: tuple[int, int] = (200, 200)) -> np.ndarray:
    assert path.is_file() and path.stat().st_size > 0
    img = imread(path)
    assert img.ndim == 3 and img.shape[1] >= min_wh[0] and img.shape[0] >= min_wh[1]
    return img


def test_group_runs_accepts_seed_run_and_root_dirs(runs: Path) -> None:
    demo = runs / "demo"
    assert group_runs([demo]) == {"demo": [demo / "seed_0", demo / "seed_1"]}
    # a seed dir and its parent given together count once; order of first appearance kept
    g = group_runs([runs / "other" / "seed_0", demo / "seed_1", demo])
    assert list(g) == ["other", "demo"]
    assert g["demo"] == [demo / "seed_1", demo / "seed_0"]
    assert list(group_runs([runs])) == ["demo", "other"]
    with pytest.raises(ExplabError, match="holds no runs"):
        group_runs([runs / "demo" / "seed_0" / "exploration"])


def test_explicit_seed_dirs_are_curves_of_their_own(runs: Path, tmp_path: Path) -> None:
    demo = runs / "demo"
    # two seeds of one run named one by one: two curves, not an average
    g = group_runs([demo / "seed_0", demo / "seed_1"])
    assert g == {"demo/seed_0": [demo / "seed_0"], "demo/seed_1": [demo / "seed_1"]}
    # the run's folder given as well (before or after) averages them again, as one curve
    assert group_runs([demo / "seed_1", demo / "seed_0", demo]) == {
        "demo": [demo / "seed_1", demo / "seed_0"]}
    assert group_runs([demo, demo / "seed_0"]) == {"demo": [demo / "seed_0", demo / "seed_1"]}
    # a lone seed of a run keeps the run's name; a run root still averages per run
    assert group_runs([demo / "seed_1", runs / "other"]) == {
        "demo": [demo / "seed_1"], "other": [runs / "other" / "seed_0"]}
    assert group_runs([runs]) == {"demo": [demo / "seed_0", demo / "seed_1"],
                                  "other": [runs / "other" / "seed_0"]}
    # same-named runs elsewhere are told apart, seeds of each kept separate
    write_eval(tmp_path / "elsewhere" / "demo" / "seed_0", [0, 100], [0.0, 0.1])
    g = group_runs([demo / "seed_0", tmp_path / "elsewhere" / "demo" / "seed_0"])
    assert list(g) == ["runs/demo/seed_0", "elsewhere/demo/seed_0"]


def test_explicit_seeds_with_disjoint_steps_plot_as_two_curves(tmp_path: Path) -> None:
    """Seeds that cannot be averaged (disjoint steps) can still be plotted one by one."""
    run = tmp_path / "x"
    write_eval(run / "seed_0", [0, 100, 200], [0.0, 0.1, 0.2])
    write_eval(run / "seed_1", [1000, 1100], [0.5, 0.6])
    with pytest.raises(ExplabError, match="disjoint step ranges.*seed directories"):
        plot_curves([run], tmp_path / "avg.png")
    assert_png(plot_curves([run / "seed_0", run / "seed_1"], tmp_path / "two.png"))
    # heatmap file names stay <run>_<seed>, whichever label the seed's curve got
    write_visits(run / "seed_0")
    write_visits(run / "seed_1")
    both = ["x_seed_0_heatmap.png", "x_seed_1_heatmap.png"]
    for args, names in (([run / "seed_0", run / "seed_1"], both), ([run], both),
                        ([run / "seed_1"], ["x_seed_1_heatmap.png"])):
        assert [p.name for p in plot_heatmaps(args, tmp_path / "maps")] == names


def test_plot_curves_mean_and_std(runs: Path, tmp_path: Path) -> None:
    out = plot_curves([runs / "demo", runs / "other" / "seed_0"], tmp_path / "fig" / "c.png")
    assert out == tmp_path / "fig" / "c.png"
    img = assert_png(out)
    h, w = img.shape[:2]  # cropped tight, so about the figure's size
    assert 0.8 * 4.2 * DPI < h <= 1.1 * 4.2 * DPI and 0.8 * 6.4 * DPI < w <= 1.1 * 6.4 * DPI
    assert_png(plot_curves([runs], tmp_path / "s.png", metric="eval/success", title="success"))


def test_plot_curves_missing_metric_lists_columns(runs: Path, tmp_path: Path) -> None:
    with pytest.raises(ExplabError) as err:
        plot_curves([runs / "demo"], tmp_path / "x.png", metric="eval/nope")
    msg = str(err.value)
    assert "eval/nope" in msg
    for col in ("eval/return", "eval/success", "eval/length"):
        assert col in msg
    with pytest.raises(ExplabError, match="no metrics.csv"):
        plot_curves([runs / "demo"], tmp_path / "x.png", metric="train/episode_return")
    assert not (tmp_path / "x.png").exists()


def test_plot_heatmap_synthetic(runs: Path, tmp_path: Path) -> None:
    out = plot_heatmap(runs / "demo" / "seed_0", tmp_path / "h.png")
    img = assert_png(out)
    # cropped to the drawing (bbox_inches="tight"), so at most the figure's size
    h, w = img.shape[:2]
    assert 0.5 * 4.8 * DPI < h <= 4.8 * DPI and 0.5 * 5.6 * DPI < w <= 5.6 * DPI
    # red start and green goal outlines are drawn
    rgb = img[..., :3]
    assert ((rgb[..., 0] > 0.9) & (rgb[..., 1] < 0.2) & (rgb[..., 2] < 0.2)).any()
    assert ((rgb[..., 1] > 0.7) & (rgb[..., 0] < 0.4) & (rgb[..., 2] < 0.4)).any()
    with pytest.raises(ExplabError, match="visits.npz"):
        plot_heatmap(runs / "demo" / "seed_1", tmp_path / "h2.png")
    written = plot_heatmaps([runs / "demo" / "seed_0"], tmp_path / "maps")
    assert written == [tmp_path / "maps" / "demo_seed_0_heatmap.png"]
    assert_png(written[0])


def test_plot_heatmap_from_real_training(tmp_path: Path) -> None:
    from explab.config import build_config
    from explab.training import Trainer

    cfg = build_config(overrides=[
        "env.id=minigrid:MiniGrid-Empty-5x5-v0", "total_steps=1024", "env.num_envs=4",
        "ppo.num_steps=64", "eval.episodes=4", "eval.num_envs=2", "progress=false",
        "tensorboard=false", f"run_root={tmp_path}", "name=t",
    ])
    with Trainer(cfg) as tr:
        tr.train()
    run = tmp_path / "t" / "seed_0"
    assert (run / "exploration" / "visits.npz").is_file()
    assert_png(plot_heatmap(run, tmp_path / "real.png"))
    assert_png(plot_curves([tmp_path / "t"], tmp_path / "real_curve.png"))
    assert_png(plot_curves([run], tmp_path / "cov.png", metric="explore/coverage"))


# ---------------------------------------------------------------------------------------------
# heatmaps of binned (non-grid) probes and visit counts

EXTENT = [-1.2, 0.6, -0.07, 0.07]  # MountainCar: position x velocity


def write_binned_visits(seed_dir: Path, nx: int = 20, ny: int = 12, **extra: object) -> np.ndarray:
    """A binned probe's file: only the bins with x_bin >= 15 and y_bin < 3 were visited."""
    first = np.full((nx, ny), -1, dtype=np.int64)
    first[15:, :3] = np.arange(5 * 3).reshape(5, 3) * 100
    counts = np.where(first >= 0, 10 ** (np.maximum(first, 0) // 400), 0)  # 1 to 1000 visits
    path = seed_dir / "exploration" / "visits.npz"
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays: dict[str, object] = {
        "first_visit": first, "counts": counts, "reachable": np.ones((nx, ny), dtype=bool),
        "extent": np.array(EXTENT), "labels": np.array(["position", "velocity"]),
    }
    arrays.update(extra)
    np.savez_compressed(path, **{k: v for k, v in arrays.items() if v is not None})
    return first


def pixel_at(fig, ax, x: float, y: float) -> np.ndarray:
    """RGB (0-255) of the drawn figure at data point (x, y) of ``ax``."""
    fig.canvas.draw()
    buf = np.asarray(fig.canvas.buffer_rgba())
    px, py = ax.transData.transform((x, y))
    return buf[buf.shape[0] - 1 - int(py), int(px), :3]


def test_binned_first_visit_map_has_the_axes_and_blank_unvisited_bins(tmp_path: Path) -> None:
    run = tmp_path / "car" / "seed_0"
    first = write_binned_visits(run)
    out = plot_heatmap(run, tmp_path / "car.png")
    h, w = assert_png(out).shape[:2]
    assert 0.5 * 4.8 * DPI < h <= 4.8 * DPI and 0.5 * 5.6 * DPI < w <= 5.6 * DPI

    fig = heatmap_figure(run)
    ax, cax = fig.axes
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("position", "velocity")
    assert np.allclose(ax.get_xlim(), EXTENT[:2]) and np.allclose(ax.get_ylim(), EXTENT[2:])
    assert cax.get_ylabel() == "training step of first visit"
    assert "coverage 6.2% (15/240 reachable bins)" in ax.get_title()
    values = ax.images[0].get_array()  # rows are y bins
    assert values.shape == (12, 20)
    assert np.array_equal(values.mask, (first < 0).T)
    assert np.array_equal(values.filled(-1), first.T)
    # x first, y upwards: the visited corner is at high position and low velocity, drawn in
    # colour; the opposite corner is blank (white)
    visited = pixel_at(fig, ax, 0.55, -0.065)
    blank = pixel_at(fig, ax, -1.15, 0.065)
    assert (blank == 255).all()
    assert not (visited > 240).all()


def test_visit_count_maps_for_grid_and_binned_files(runs: Path, tmp_path: Path) -> None:
    from matplotlib.colors import LogNorm

    grid_run = runs / "demo" / "seed_0"
    car_run = tmp_path / "car" / "seed_0"
    write_binned_visits(car_run)
    write_eval(car_run, [0, 100], [0.0, 0.5])
    for run, name in ((grid_run, "grid"), (car_run, "car")):
        out = plot_visit_counts(run, tmp_path / f"{name}_counts.png")
        assert out == tmp_path / f"{name}_counts.png"
        h, w = assert_png(out).shape[:2]
        assert 0.5 * 4.8 * DPI < h <= 4.8 * DPI and 0.5 * 5.6 * DPI < w <= 5.6 * DPI
        fig = heatmap_figure(run, kind="counts")
        ax, cax = fig.axes
        counts = np.load(run / "exploration" / "visits.npz")["counts"]
        image = ax.images[-1]  # the grid's rendering comes first
        assert isinstance(image.norm, LogNorm) and image.norm.vmax == counts.max()
        assert np.array_equal(image.get_array().mask, (counts == 0).T)
        assert cax.get_ylabel() == "visits (log scale)"
    # the grid's start and goal are outlined on the counts map too
    rgb = assert_png(tmp_path / "grid_counts.png")[..., :3]
    assert ((rgb[..., 0] > 0.9) & (rgb[..., 1] < 0.2) & (rgb[..., 2] < 0.2)).any()
    written = plot_heatmaps([grid_run, car_run], tmp_path / "maps", kind="counts")
    assert [p.name for p in written] == ["demo_seed_0_counts.png", "car_seed_0_counts.png"]
    with pytest.raises(ExplabError, match="kind 'nope'"):
        plot_heatmap(car_run, tmp_path / "x.png", kind="nope")  # type: ignore[arg-type]


def test_grid_map_unchanged_by_the_kind_argument(runs: Path, tmp_path: Path) -> None:
    """first_visit is the default kind, and a MiniGrid file draws as it always has."""
    a = plot_heatmap(runs / "demo" / "seed_0", tmp_path / "a.png")
    b = plot_heatmap(runs / "demo" / "seed_0", tmp_path / "b.png", kind="first_visit")
    assert np.array_equal(imread(a), imread(b))
    ax = heatmap_figure(runs / "demo" / "seed_0").axes[0]
    assert len(ax.images) == 2 and ax.get_xticks().size == 0
    assert "reachable cells" in ax.get_title()


def test_visits_file_without_image_or_extent_is_one_clear_error(tmp_path: Path) -> None:
    run = tmp_path / "odd" / "seed_0"
    write_binned_visits(run, extent=None, labels=None)
    for kind in ("first_visit", "counts"):
        with pytest.raises(ExplabError, match="neither 'image'.*nor 'extent'"):
            plot_heatmap(run, tmp_path / "odd.png", kind=kind)  # type: ignore[arg-type]
    assert not (tmp_path / "odd.png").exists()
    write_binned_visits(run, labels=None)
    with pytest.raises(ExplabError, match="lacks labels"):
        plot_heatmap(run, tmp_path / "odd.png")
    write_binned_visits(run, extent=np.array([0.6, -1.2, 0.0, 1.0]))
    with pytest.raises(ExplabError, match="xmin < xmax"):
        plot_heatmap(run, tmp_path / "odd.png")


def test_a_binned_map_with_a_floor_plan_draws_it_under_the_bins_with_its_markers(tmp_path: Path) -> None:
    run = tmp_path / "maze" / "seed_0"
    plan = np.full((24, 40, 3), 255, dtype=np.uint8)
    plan[:, :2] = 0  # a dark wall along the left edge (the top row is ymax)
    write_binned_visits(run, plan=plan, spawns=np.array([[0.5, -0.06]]), goals=np.array([[-1.0, 0.06]]))
    fig = heatmap_figure(run)
    ax = fig.axes[0]
    assert len(ax.images) == 2 and ax.images[0].get_array().shape == (24, 40, 3)  # plan first
    assert ax.images[1].get_alpha() == 0.75 and len(ax.collections) == 2  # spawns, goals
    assert (pixel_at(fig, ax, -1.195, 0.0) < 60).all()  # the wall shows through, unvisited
    assert np.allclose(ax.get_xlim(), EXTENT[:2])
    for bad, match in (({"plan": np.zeros((3, 4, 2))}, "'plan' must be"),
                       ({"spawns": np.zeros(3)}, "'spawns' must be")):
        write_binned_visits(run, **bad)
        with pytest.raises(ExplabError, match=match):
            plot_heatmap(run, tmp_path / "bad.png")
