"""``make demo``: PPO + RND and plain PPO on one sparse-reward task, same budget, then plots.

The two runs train side by side in two processes, one core each, with a progress bar each.
Each invocation trains into run directories of its own and plots only those, so an earlier
demo's runs are never averaged into the new figures nor deleted unless asked (``fresh``).
"""

from __future__ import annotations

import multiprocessing as mp
import shutil
from pathlib import Path

from explab import analysis
from explab.config import build_config
from explab.errors import ExplabError
from explab.experiments.presets import get_preset
from explab.training import Trainer
from explab.training.trainer import default_run_dir

DEMO_PRESETS = ("demo-rnd", "demo-ppo")


def _train_one(name: str, overrides: list[str], position: int) -> dict[str, float]:
    trainer = Trainer(build_config(get_preset(name), overrides=overrides))
    try:
        return trainer.train(bar_position=position)
    finally:
        trainer.close()


def _refuse_name(overrides: list[str]) -> None:
    """The two runs are told apart by their preset's name; one name= would put both in one
    folder (and the second would refuse to train over the first)."""
    for item in overrides:
        if item.split("=", 1)[0].strip() == "name":
            raise ExplabError(
                f"the demo names its two runs itself ({', '.join(DEMO_PRESETS)}), so '{item}' "
                f"cannot apply; drop it. To keep this demo apart from another, pass "
                f"run_root=<folder> or another seed=")


def _clear_run_dirs(run_dirs: list[Path], fresh: bool) -> None:
    """Refuse to train over earlier runs, naming them and the ways on; with ``fresh``,
    delete them and say so."""
    existing = [d for d in run_dirs if d.exists()]
    if not existing:
        return
    if not fresh:
        names = ", ".join(f"'{d}'" for d in existing)
        raise ExplabError(
            f"this demo's run directories already exist: {names} (an earlier demo with the "
            f"same run_root and seed). To keep them, pass a new run_root=<folder> or another "
            f"seed=; to start over, `explab demo --fresh` (run_demo(fresh=True)) deletes them")
    for d in existing:
        print(f"fresh: deleting the earlier run '{d}'")
        shutil.rmtree(d)


def run_demo(
    run_root: str = "runs/demo",
    out_dir: Path | None = Path("runs/demo/plots"),
    seed: int = 0,
    overrides: list[str] | None = None,
    fresh: bool = False,
) -> dict[str, dict[str, float]]:
    """Train both presets and draw their curves and first-visit maps into ``out_dir``
    (``None``: ``<run_root>/plots``).

    ``overrides`` apply to both runs (a smaller budget, another seed), so the comparison
    stays fair; a bad one, a ``name=``, or run directories left by an earlier demo fail here,
    before anything trains or is deleted. ``fresh=True`` deletes those earlier run
    directories (and prints each) instead of refusing.
    """
    user_overrides = list(overrides or [])
    _refuse_name(user_overrides)
    overrides = [f"run_root={run_root}", f"seed={seed}", *user_overrides]
    cfgs = {name: build_config(get_preset(name), overrides=overrides) for name in DEMO_PRESETS}
    run_dirs = {name: default_run_dir(cfg) for name, cfg in cfgs.items()}
    _clear_run_dirs(list(run_dirs.values()), fresh)
    ctx = mp.get_context("spawn")
    with ctx.Pool(len(DEMO_PRESETS)) as pool:
        jobs = [pool.apply_async(_train_one, (name, overrides, i)) for i, name in enumerate(DEMO_PRESETS)]
        results = dict(zip(DEMO_PRESETS, (job.get() for job in jobs)))
        # Let the workers exit on their own: the context manager's terminate() kills them,
        # and the semaphores they made are then reported as leaked at shutdown.
        pool.close()
        pool.join()

    cfg = cfgs[DEMO_PRESETS[0]]
    where = f"{cfg.env.id.split(':', 1)[1]}, layout seed {cfg.minigrid.layout_seed}"
    # This invocation's seed directories only: each is a curve of its own, so another seed
    # trained earlier into the same run folders is neither averaged in nor a reason to fail.
    seed_dirs = list(run_dirs.values())
    out_dir = Path(out_dir) if out_dir is not None else Path(cfg.run_root) / "plots"
    out_dir.mkdir(parents=True, exist_ok=True)
    figures = [
        analysis.plot_curves(seed_dirs, out_dir / "demo_eval_return.png", metric="eval/return",
                    title=f"{where}: eval return ({cfg.eval.episodes} episodes)"),
        analysis.plot_curves(seed_dirs, out_dir / "demo_eval_success.png", metric="eval/success",
                    title=f"{where}: eval success rate"),
    ]
    for name, run_dir in run_dirs.items():
        figures.append(analysis.plot_heatmap(run_dir, out_dir / f"{name}_first_visits.png"))
    print(f"\nfinal evaluation ({cfg.eval.episodes} episodes, seed {cfg.seed}):")
    for name, res in results.items():
        print(f"  {name:10s} return={res['eval/return']:.3f}  success={res['eval/success']:.2f}")
    print("figures:")
    for figure in figures:
        print(f"  {figure}")
    return results
