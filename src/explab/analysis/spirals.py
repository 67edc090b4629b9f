"""The double spiral's detachment numbers: each spiral's cells and centre, from the run's
saved exploration background or, for a run archived before the probe saved them, its env."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from explab.config import load_yaml


def spiral_masks(run_dir: Path) -> tuple[tuple[np.ndarray, np.ndarray], tuple[Any, Any]] | None:
    """The two spirals' cells and centres of the run's env, if it has them (the double
    spiral); None for any other env. The run's exploration probe saves them in
    ``visits.npz`` (``spiral_cells``, ``spiral_centres``); a run archived before it did has
    them from its env, built again (:func:`_spiral_masks_from_env`)."""
    with np.load(run_dir / "exploration" / "visits.npz") as data:
        if "spiral_cells" in data.files and "spiral_centres" in data.files:
            cells, centres = data["spiral_cells"], data["spiral_centres"]
            return ((np.asarray(cells[0], bool), np.asarray(cells[1], bool)),
                    tuple(tuple(int(v) for v in c) for c in centres))
    return _spiral_masks_from_env(run_dir)


def _spiral_masks_from_env(run_dir: Path) -> tuple[tuple[np.ndarray, np.ndarray], tuple[Any, Any]] | None:
    """:func:`spiral_masks` for a run whose ``visits.npz`` predates them: its env made from
    its config (MiniGrid, imported only here) and asked."""
    from explab.envs.minigrid import make_minigrid
    from explab.envs.suite import split_env_id

    try:
        saved = load_yaml(run_dir / "config.yaml")
        suite, env_id = split_env_id(saved["env"]["id"])
    except Exception:  # noqa: BLE001  (a run without a readable config has no spirals to show)
        return None
    if suite != "minigrid":
        return None
    env = make_minigrid(env_id)
    try:
        base = env.unwrapped
        cells, centres = getattr(base, "spiral_cells", None), getattr(base, "spiral_centres", None)
        if cells is None or centres is None:
            return None
        return (np.asarray(cells[0], bool), np.asarray(cells[1], bool)), tuple(centres)
    finally:
        env.close()


def spiral_metrics(run_dir: Path, masks: tuple[np.ndarray, np.ndarray],
                   centres: tuple[Any, Any]) -> dict[str, float]:
    """The share of each spiral's cells the run visited and whether it reached each centre:
    the detachment problem as numbers (a run that explores one spiral to its centre and
    little of the other is detached)."""
    with np.load(run_dir / "exploration" / "visits.npz") as data:
        visited = data["first_visit"] >= 0
    out: dict[str, float] = {}
    for side, mask, centre in zip(("left", "right"), masks, centres):
        out[f"{side}_explored"] = float((visited & mask).sum() / max(1, mask.sum()))
        out[f"{side}_centre"] = float(visited[tuple(centre)])
    return out
