"""Plots from run directories: curves over seeds, first-visit heatmaps, clear errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from matplotlib.image import imread

from explab.analysis import group_runs, plot_curves, plot_heatmap, plot_heatmaps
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
    tr = Trainer(cfg)
    try:
        tr.train()
    finally:
        tr.close()
    run = tmp_path / "t" / "seed_0"
    assert (run / "exploration" / "visits.npz").is_file()
    assert_png(plot_heatmap(run, tmp_path / "real.png"))
    assert_png(plot_curves([tmp_path / "t"], tmp_path / "real_curve.png"))
    assert_png(plot_curves([run], tmp_path / "cov.png", metric="explore/coverage"))
