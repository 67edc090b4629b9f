"""``make demo``: PPO + RND and plain PPO on one sparse-reward task, same budget, then plots.

The two runs train side by side in two processes, one core each, with a progress bar each.
"""

from __future__ import annotations

import multiprocessing as mp
import shutil
from pathlib import Path

from explab.config import build_config
from explab.experiments.presets import get_preset

DEMO_PRESETS = ("demo-rnd", "demo-ppo")


def _train_one(name: str, run_root: str, seed: int, position: int, overrides: list[str]) -> dict[str, float]:
    from explab.training import Trainer

    cfg = build_config(get_preset(name), overrides=[f"run_root={run_root}", f"seed={seed}", *overrides])
    trainer = Trainer(cfg)
    try:
        return trainer.train(bar_position=position)
    finally:
        trainer.close()


def run_demo(
    run_root: str = "runs/demo",
    out_dir: Path = Path("runs/demo/plots"),
    seed: int = 0,
    overrides: list[str] | None = None,
) -> dict[str, dict[str, float]]:
    """``overrides`` apply to both runs (a smaller budget, say), so the comparison stays fair."""
    from explab.analysis import plot_curves, plot_heatmap

    overrides = list(overrides or [])
    build_config(get_preset(DEMO_PRESETS[0]), overrides=overrides)  # bad overrides fail here, once

    groups = [Path(run_root) / name for name in DEMO_PRESETS]
    for group in groups:
        if (group / f"seed_{seed}").exists():  # the demo always starts fresh
            shutil.rmtree(group / f"seed_{seed}")
    ctx = mp.get_context("spawn")
    with ctx.Pool(len(DEMO_PRESETS)) as pool:
        jobs = [
            pool.apply_async(_train_one, (name, run_root, seed, i, overrides))
            for i, name in enumerate(DEMO_PRESETS)
        ]
        results = dict(zip(DEMO_PRESETS, (job.get() for job in jobs)))
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    env_name = get_preset(DEMO_PRESETS[0])["env"]["id"].split(":", 1)[1]
    figures = [
        plot_curves(groups, out_dir / "demo_eval_return.png", metric="eval/return",
                    title=f"{env_name}, layout seed 1: eval return (50 episodes)"),
        plot_curves(groups, out_dir / "demo_eval_success.png", metric="eval/success",
                    title=f"{env_name}, layout seed 1: eval success rate"),
    ]
    for group in groups:
        figures.append(plot_heatmap(group / f"seed_{seed}", out_dir / f"{group.name}_first_visits.png"))
    print("\nfinal evaluation (50 episodes):")
    for name, res in results.items():
        print(f"  {name:10s} return={res['eval/return']:.3f}  success={res['eval/success']:.2f}")
    print("figures:")
    for figure in figures:
        print(f"  {figure}")
    return results
