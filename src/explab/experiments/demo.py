"""``make demo``: PPO + RND and plain PPO on one sparse-reward task, same budget, then plots.

The two runs train side by side in two processes, one core each, with a progress bar each.
"""

from __future__ import annotations

import multiprocessing as mp
import shutil
from pathlib import Path

from explab.config import build_config
from explab.experiments.presets import get_preset
from explab.training.trainer import default_run_dir

DEMO_PRESETS = ("demo-rnd", "demo-ppo")


def _train_one(name: str, overrides: list[str], position: int) -> dict[str, float]:
    from explab.training import Trainer

    trainer = Trainer(build_config(get_preset(name), overrides=overrides))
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
    """``overrides`` apply to both runs (a smaller budget, another seed), so the comparison
    stays fair; a bad one fails here, before anything trains."""
    from explab.analysis import plot_curves, plot_heatmap

    overrides = [f"run_root={run_root}", f"seed={seed}", *(overrides or [])]
    cfgs = {name: build_config(get_preset(name), overrides=overrides) for name in DEMO_PRESETS}
    run_dirs = {name: default_run_dir(cfg) for name, cfg in cfgs.items()}
    for run_dir in run_dirs.values():
        if run_dir.exists():  # the demo always starts fresh
            shutil.rmtree(run_dir)
    ctx = mp.get_context("spawn")
    with ctx.Pool(len(DEMO_PRESETS)) as pool:
        jobs = [pool.apply_async(_train_one, (name, overrides, i)) for i, name in enumerate(DEMO_PRESETS)]
        results = dict(zip(DEMO_PRESETS, (job.get() for job in jobs)))
        # Let the workers exit on their own: the context manager's terminate() kills them,
        # and the semaphores they made are then reported as leaked at shutdown.
        pool.close()
        pool.join()

    cfg = cfgs[DEMO_PRESETS[0]]
    where = f"{cfg.env.id.split(':', 1)[1]}, layout seed {cfg.env.layout_seed}"
    groups = [run_dir.parent for run_dir in run_dirs.values()]
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    figures = [
        plot_curves(groups, out_dir / "demo_eval_return.png", metric="eval/return",
                    title=f"{where}: eval return ({cfg.eval.episodes} episodes)"),
        plot_curves(groups, out_dir / "demo_eval_success.png", metric="eval/success",
                    title=f"{where}: eval success rate"),
    ]
    for name, run_dir in run_dirs.items():
        figures.append(plot_heatmap(run_dir, out_dir / f"{name}_first_visits.png"))
    print(f"\nfinal evaluation ({cfg.eval.episodes} episodes):")
    for name, res in results.items():
        print(f"  {name:10s} return={res['eval/return']:.3f}  success={res['eval/success']:.2f}")
    print("figures:")
    for figure in figures:
        print(f"  {figure}")
    return results
