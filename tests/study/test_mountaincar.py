"""The MountainCarContinuous presets: they build, differ only in the bonus, train a few updates
with finite ICM bonuses and a position x velocity map, and the ``mountaincar`` study runs
them end to end (and skips them the second time). The learning
result itself is the sweep's: 300k steps x 8 runs is no unit test."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from explab.config import build_config
from explab.envs import get_suite
from explab.experiments.presets import get_preset
from explab.training import Trainer
from explab.training.metrics import read_csv

PRESETS = ("mountaincar-ppo", "mountaincar-icm")

# A few updates: short rollouts, one-episode evaluations (an episode is 999 steps).
TINY = ["total_steps=512", "ppo.num_steps=32", "eval.every_steps=256", "eval.episodes=1",
        "eval.num_envs=1", "checkpoint_every_steps=256", "progress=false", "tensorboard=false"]


def test_the_presets_build_and_differ_only_in_the_bonus():
    ppo, icm = (build_config(get_preset(name)).to_dict() for name in PRESETS)
    assert ppo["env"]["id"] == icm["env"]["id"] == "gym:MountainCarContinuous-v0"
    assert ppo["total_steps"] == icm["total_steps"] == 300_000
    assert ppo["gym"]["scale_obs"] and icm["gym"]["scale_obs"]
    assert ppo["intrinsic"]["method"] == "none" and icm["intrinsic"]["method"] == "icm"
    for key in ("env", "gym", "model", "ppo", "eval", "total_steps"):
        assert ppo[key] == icm[key], key


def test_scaled_observations_lie_in_the_unit_box_and_the_probe_bins_the_raw_ones():
    raw_cfg = build_config({"env": {"id": "gym:MountainCarContinuous-v0", "num_envs": 4}})
    cfg = build_config(get_preset("mountaincar-icm"), overrides=["env.num_envs=4"])
    suite = get_suite(cfg)
    raw_envs, envs = suite.make_vector_env(raw_cfg, 4), suite.make_vector_env(cfg, 4)
    try:
        assert envs.single_observation_space.low.tolist() == [-1.0, -1.0]
        assert envs.single_observation_space.high.tolist() == [1.0, 1.0]
        raw_probe, probe = suite.probe(raw_cfg, raw_envs), suite.probe(cfg, envs)
        assert probe.background()["extent"].tolist() == raw_probe.background()["extent"].tolist()
        raw_obs, _ = raw_envs.reset(seed=3)
        obs, _ = envs.reset(seed=3)
        rng = np.random.default_rng(0)
        for _ in range(200):  # pushing one way, then the other: the car swings
            a = rng.uniform(-1, 1, size=(4, 1)).astype(np.float32)
            raw_obs, *_ = raw_envs.step(a)
            obs, *_ = envs.step(a)
            assert np.all(np.abs(obs) <= 1.0 + 1e-6)
            np.testing.assert_allclose(obs[:, 0], (raw_obs[:, 0] + 0.3) / 0.9, atol=1e-5)
            np.testing.assert_allclose(obs[:, 1], raw_obs[:, 1] / 0.07, atol=1e-5)
            np.testing.assert_array_equal(probe.cells(obs, {}), raw_probe.cells(raw_obs, {}))
    finally:
        raw_envs.close()
        envs.close()


def test_a_tiny_icm_run_maps_position_by_velocity_with_finite_bonuses(tmp_path):
    cfg = build_config(get_preset("mountaincar-icm"), overrides=[*TINY, f"run_root={tmp_path}"])
    trainer = Trainer(cfg)
    try:
        trainer.train()
        bonus = trainer.intrinsic.compute(trainer.buffer.transitions())
        assert bonus.shape == (32, 8)
        assert bool(torch.isfinite(bonus).all()) and float(bonus.min()) >= 0.0
    finally:
        trainer.close()
    run = tmp_path / "mountaincar-icm" / "seed_0"
    with np.load(run / "exploration" / "visits.npz") as v:
        assert v["labels"].tolist() == ["position", "velocity"]
        assert v["extent"].tolist() == pytest.approx([-1.2, 0.6, -0.07, 0.07])
        assert v["first_visit"].shape == (40, 40) and (v["first_visit"] >= 0).sum() > 1
    rows = read_csv(run / "metrics.csv")
    assert len(rows) == 2
    for row in rows:
        assert math.isfinite(row["intrinsic/raw_mean"]) and row["intrinsic/raw_mean"] > 0
        assert math.isfinite(row["icm/inverse_loss"]) and math.isfinite(row["icm/forward_loss"])
    assert len(read_csv(run / "eval.csv")) == 2


def test_the_study_trains_tabulates_draws_and_then_skips_finished_runs(tmp_path, capsys):
    """The ``mountaincar`` study (``explab sweep mountaincar``, then ``explab report
    mountaincar``) at a tiny budget: both presets' runs, the page's table and figures, and a
    second sweep that trains nothing; a run made with other settings is refused."""
    from explab.analysis.report import write_report
    from explab.errors import ConfigError
    from explab.experiments import get_study
    from explab.experiments.sweep import sweep

    study = get_study("mountaincar")
    assert [c.key for c in study.cells(seeds=[0])] == ["mountaincar/ppo", "mountaincar/icm"]
    root, said = tmp_path / "runs", []
    tiny = [o for o in TINY if not o.startswith("total_steps=")]
    assert len(sweep(study, 512, seeds=[0], root=root, overrides=tiny, log=said.append)) == 2
    out = write_report(study, root=root, out=tmp_path / "mountaincar.md", budget=512)
    text = out.read_text()
    assert "| MountainCarContinuous | PPO |" in text and "| MountainCarContinuous | PPO + ICM |" in text
    assert "## First evaluation return ≥ 90" in text
    for name in ("eval_return.png", "eval_success.png", "mountaincar_ppo_seed_0.png",
                 "mountaincar_icm_seed_0.png"):
        assert (tmp_path / "img" / "mountaincar" / name).stat().st_size > 0
    said.clear()
    assert sweep(study, 512, seeds=[0], root=root, overrides=tiny, log=said.append) == []
    assert sum(line.startswith("  done") for line in said) == 2
    with pytest.raises(ConfigError, match="other settings"):
        sweep(study, 512, seeds=[0], root=root, overrides=[*tiny, "ppo.lr=1e-3"], log=said.append)
