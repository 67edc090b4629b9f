"""Numbers that mean what they say (issue 29): success counted over every episode, runs that
train at least their total_steps, the best evaluated policy kept, report pages that name
their commit and figures that show a curve of one point."""

from __future__ import annotations

import math
import subprocess
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import explab
from explab.config import build_config, load_yaml
from explab.errors import ExplabError
from explab.training import Trainer
from explab.training.episodes import Episode, success_means
from explab.training.metrics import read_csv
from explab.training.trainer import BEST, resume_config


class GoalOnlyEnv(gym.Env):
    """Episodes of 3 steps; every second episode of an env reaches the goal, and only then
    does the env set ``info["is_success"]``, as many users' envs do."""

    observation_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
    action_space = gym.spaces.Discrete(2)

    def __init__(self) -> None:
        self.episode = 0

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self.t = 0
        self.episode += 1
        return np.zeros(2, np.float32), {}

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict]:
        self.t += 1
        done = self.t == 3
        goal = done and self.episode % 2 == 0
        return np.full(2, self.t / 3, np.float32), float(goal), done, False, {"is_success": True} if goal else {}


gym.register("ExplabTest-GoalOnly-v0", entry_point=GoalOnlyEnv)


def _cfg(tmp_path: Path, *extra: str):
    return build_config(None, None, [
        "env.id=gym:ExplabTest-GoalOnly-v0", "env.num_envs=2", "ppo.num_steps=12",
        "ppo.num_minibatches=1", "ppo.epochs=1", "total_steps=96", "eval.every_steps=24",
        "eval.episodes=4", "eval.num_envs=2", "progress=false", "tensorboard=false",
        f"run_root={tmp_path}", "checkpoint_every_steps=48", *extra])


def _train(cfg, **kw) -> Trainer:
    tr = Trainer(cfg, **kw)
    try:
        tr.train()
    finally:
        tr.close()
    return tr


# ----------------------------------------------------------------------------- item 1
def test_an_episode_without_is_success_is_a_failure_once_the_env_has_reported_it() -> None:
    eps = [Episode(0, 1.0, 3, 1.0, {}), *(Episode(0, 0.0, 3, None, {}) for _ in range(3))]
    assert success_means(eps, "eval") == {"eval/success": 0.25, "eval/success_reported": 1.0}
    none = [Episode(0, 0.0, 3, None, {})] * 2
    assert success_means(none, "train") == {}  # an env that never reported success has none
    assert success_means(none, "train", seen=True) == {"train/success": 0.0, "train/success_reported": 0.0}


def test_success_means_the_same_in_training_evaluation_and_eval_of_a_checkpoint(tmp_path: Path) -> None:
    tr = _train(_cfg(tmp_path))
    train, ev = read_csv(tr.run_dir / "metrics.csv"), read_csv(tr.run_dir / "eval.csv")
    # half the episodes reach the goal: success is 0.5, not the 1.0 of the episodes reporting it
    rows = [r for r in train if math.isfinite(r.get("train/success", math.nan))]
    wins = sum(r["train/success"] * r["train/episodes"] for r in rows)
    assert abs(wins / sum(r["train/episodes"] for r in rows) - 0.5) < 0.1
    assert all(r["train/success_reported"] < r["train/episodes"] for r in rows)
    assert [r["eval/success"] for r in ev] == [0.5] * 4
    assert [r["eval/success_reported"] for r in ev] == [2.0] * 4
    assert [r["eval/return"] for r in ev] == [0.5] * 4
    # `explab eval` knows from the checkpoint that this env reports success
    from explab.training.loading import evaluate_checkpoint

    out = evaluate_checkpoint(tr.run_dir, episodes=4)
    assert out["eval/success"] == out["eval/return"] == 0.5


def test_a_report_counts_the_episodes_before_the_first_reported_success_as_failures(tmp_path: Path) -> None:
    from explab.analysis.success import success_curve

    (tmp_path / "metrics.csv").write_text(
        "step,train/episodes,train/success\n100,4,\n200,4,0.5\n")
    curve = success_curve(tmp_path, window=8)
    assert list(curve.ratio) == [0.0, 0.25]  # 2 successes in 8 episodes, not 2 in 4


# ----------------------------------------------------------------------------- item 2
def test_a_run_trains_at_least_its_total_steps_and_says_what_runs(tmp_path: Path) -> None:
    tr = _train(_cfg(tmp_path, "total_steps=100", "eval.episodes=0"))  # 24 steps an update
    assert tr.global_step == 120 and tr.final_step == 120
    assert "total_steps=100 is not a whole number of updates of 24 steps" in (tr.run_dir / "log.txt").read_text()
    assert read_csv(tr.run_dir / "metrics.csv")[-1]["step"] == 120
    # extending it rounds up the same way
    tr = _train(resume_config(tr.run_dir, ["total_steps=130"]), run_dir=tr.run_dir, resume=True)
    assert tr.global_step == 144


# ----------------------------------------------------------------------------- item 4
def _scripted(tr: Trainer, returns: list[float]) -> None:
    """The trainer's evaluations score ``returns`` in turn."""
    left = list(returns)
    tr.evaluator.run = lambda *a, **k: {"eval/return": left.pop(0), "eval/episodes": 4.0}


def test_the_best_evaluation_is_kept_and_its_score_survives_a_resume(tmp_path: Path) -> None:
    cfg = _cfg(tmp_path, "env.id=gym:CartPole-v1")  # no success: ranked by return
    tr = Trainer(cfg)
    try:
        _scripted(tr, [1.0, 5.0])
        tr.train(stop_at_step=48)  # evaluations at 24 (1.0) and 48 (5.0), a checkpoint at 48
    finally:
        tr.close()
    best = tr.run_dir / BEST
    assert explab.load(tr.run_dir, which="best").step == 48
    first = best.read_bytes()
    tr = Trainer(resume_config(tr.run_dir), run_dir=tr.run_dir, resume=True)
    try:
        assert tr.best == {"score": [0.0, 5.0], "step": 48}
        _scripted(tr, [4.0, 6.0, 3.0])  # 48 again and 96 do not beat 5.0; 72 does
        tr.evaluate()
        assert best.read_bytes() == first
        tr.train()
    finally:
        tr.close()
    assert explab.load(tr.run_dir, which="best").step == 72
    assert explab.load(tr.run_dir).step == 96  # latest.pt: where training stopped


def test_an_evaluation_ranks_by_success_then_by_return() -> None:
    from explab.training.trainer import eval_score

    assert eval_score({"eval/success": 0.5, "eval/return": 0.1}) > eval_score({"eval/success": 0.4, "eval/return": 9.0})
    assert eval_score({"eval/return": 2.0}) > eval_score({"eval/return": 1.0})


def test_loading_the_best_checkpoint_refuses_clearly_where_there_is_none(tmp_path: Path) -> None:
    from explab.cli import main

    tr = _train(_cfg(tmp_path, "eval.episodes=0", "env.id=gym:CartPole-v1"))
    with pytest.raises(ExplabError, match="has no checkpoints/best.pt.*--checkpoint latest"):
        explab.load(tr.run_dir, which="best")
    with pytest.raises(ExplabError, match="'newest' is not one of latest, best"):
        explab.load(tr.run_dir, which="newest")
    with pytest.raises(SystemExit) as err:
        main(["eval", str(tr.run_dir), "--checkpoint", "best", "--episodes", "1"])
    assert err.value.code == 2


# ----------------------------------------------------------------------------- item 3
def test_a_report_page_names_the_command_and_commit_that_wrote_it(tmp_path: Path) -> None:
    from explab.analysis.pages import provenance, report_command
    from explab.experiments import get_study

    study = get_study("rnd-multiroom")
    command = report_command(study, "reduced", 0.25, "runs/studies", None, tmp_path / "r.md")
    assert command == f"explab report rnd-multiroom --budget reduced --budget-scale 0.25 --out {tmp_path / 'r.md'}"
    head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=False,
                          cwd=Path(explab.__file__).parent).stdout.strip()
    at = f"at commit {head}" if head else "(not a git checkout, so no commit)"  # an installed copy
    assert provenance(command).startswith(f"Generated by `{command}` ") and at in provenance(command)
    from explab.analysis.report import write_report

    text = write_report(study, root=tmp_path, out=tmp_path / "r.md", budget_scale=0.25).read_text()
    command = report_command(study, "reduced", 0.25, tmp_path, None, tmp_path / "r.md")
    assert f"Generated by `{command}` " in text and at in text and "--root" in command


# ----------------------------------------------------------------------------- item 12
def _one_eval_run(root: Path, study: str, cell: str, seed: int, step: int, ret: float) -> None:
    run = root / study / cell / f"seed_{seed}"
    run.mkdir(parents=True)
    (run / "eval.csv").write_text(f"step,eval/return\n{step},{ret}\n")
    (run / "metrics.csv").write_text(f"step,train/episodes,train/success\n{step},25,0.4\n")


def test_report_figures_mark_curves_of_few_points(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """One evaluation per run: the curves are a point each, drawn as a marker (an even grid
    of 200 copies of one point drew nothing)."""
    from explab.analysis import plots
    from explab.analysis.report import plot_study_figure
    from explab.analysis.return_report import plot_returns
    from explab.analysis.returns import collect_runs
    from explab.analysis.success import collect
    from explab.experiments import get_study

    drawn = []
    monkeypatch.setattr(plots, "save_figure", lambda fig, out, title=None: drawn.append(fig) or out)
    study = get_study("rnd-multiroom")
    spec = study.figures[0]
    cell = f"{spec.groups[0]}/{spec.methods[0]}"
    for seed in (0, 1):
        _one_eval_run(tmp_path, study.name, cell, seed, 4096, 0.1 * (seed + 1))
    runs = collect_runs(study, tmp_path)
    plot_returns(study, runs, spec.key, {g.key: 10**6 for g in study.groups}, tmp_path / "f.png")
    (line,) = drawn[-1].axes[0].lines
    assert line.get_marker() == "o" and list(line.get_xdata()) == [4096.0]
    assert line.get_ydata()[0] == pytest.approx(0.15)

    vizdoom = get_study("vizdoom")
    fig = vizdoom.figures[0]
    _one_eval_run(tmp_path, vizdoom.name, f"{fig.groups[0]}/{fig.methods[0]}", 0, 4096, 0.0)
    plot_study_figure(vizdoom, collect(vizdoom, tmp_path), fig.key, tmp_path / "g.png", 10**6)
    (line,) = drawn[-1].axes[0].lines
    assert line.get_marker() == "o" and list(line.get_xdata()) == [4096.0]


def test_a_quick_sweep_scales_its_evaluation_with_its_budget(tmp_path: Path) -> None:
    """At --budget-scale 0.25: half as many evaluations (every 32 of 32 steps, not every 16),
    each of half the episodes, so evaluation keeps the full run's share of the time."""
    from explab.experiments.sweep import sweep
    from explab.study.model import Group, Method, Study

    study = Study(
        name="quick", title="t", paper="p", seeds=(0,),
        base={"algo": "a2c", "env": {"num_envs": 2}, "a2c": {"num_steps": 8},
              "eval": {"every_steps": 64, "episodes": 4, "num_envs": 2},
              "progress": False, "tensorboard": False},
        groups=(Group("cp", "cp", "gym:CartPole-v1"),), methods=(Method("a2c", "A2C"),),
        budgets={"reduced": 128, "full": 128})
    sweep(study, "reduced", root=tmp_path, budget_scale=0.25, log=lambda s: None)
    run = study.run_dir(study.cells()[0], tmp_path)
    saved = load_yaml(run / "config.yaml")["eval"]
    assert (saved["every_steps"], saved["episodes"], saved["num_envs"]) == (32, 2, 2)
    assert [(r["step"], r["eval/episodes"]) for r in read_csv(run / "eval.csv")] == [(32, 2.0)]
    # the full budget extends the quick runs: the evaluation is no setting that changes training
    log: list[str] = []
    sweep(study, "reduced", root=tmp_path, log=log.append)
    assert log[0].strip().startswith("resume") and read_csv(run / "metrics.csv")[-1]["step"] == 128


def test_heatmaps_of_a_run_without_a_probe_say_the_env_has_none(tmp_path: Path) -> None:
    from explab.analysis.heatmaps import plot_heatmaps

    tr = _train(_cfg(tmp_path, "eval.episodes=0", "total_steps=24"))
    assert not (tr.run_dir / "exploration").exists()
    with pytest.raises(ExplabError, match="'gym:ExplabTest-GoalOnly-v0' has no exploration probe"):
        plot_heatmaps([tr.run_dir], tmp_path / "maps")
