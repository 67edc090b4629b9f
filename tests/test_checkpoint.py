"""Exact resume: an interrupted and resumed run equals an unbroken one, bit for bit."""

from __future__ import annotations

import math
import os
import signal

import pytest
import torch

from explab.config import build_config
from explab.errors import CheckpointError, ExplabError
from explab.training import Trainer
from explab.training.checkpoint import load_checkpoint
from explab.training.metrics import read_csv
from explab.training.trainer import CHECKPOINT

SCHEDULE = (
    "total_steps=768",  # 6 updates of 4 envs x 32 steps
    "eval.every_steps=256",
    "eval.episodes=4",
    "checkpoint_every_steps=256",
    "env.max_episode_steps=20",
)
VARIANTS = {
    "ff_rnd": ("intrinsic.method=rnd", "intrinsic.int_coef=0.5"),
    "lstm": ("model.core=lstm", "ppo.num_minibatches=2"),
}


def rows_equal(a: dict[str, float], b: dict[str, float], ignore: tuple[str, ...] = ()) -> bool:
    """CSV rows equal key by key, an empty cell (NaN) equal to an empty cell."""
    for k in (set(a) | set(b)) - set(ignore):
        x, y = a.get(k, math.nan), b.get(k, math.nan)
        if not (x == y or (math.isnan(x) and math.isnan(y))):
            return False
    return True


def _params(tr: Trainer) -> dict[str, torch.Tensor]:
    return {k: v.detach().clone() for k, v in tr.policy.state_dict().items()}


@pytest.mark.parametrize("variant", list(VARIANTS))
def test_interrupted_run_resumes_exactly(tmp_path, overrides, variant):
    extra = (*SCHEDULE, *VARIANTS[variant])
    cfg = build_config(overrides=overrides(*extra))

    full = Trainer(cfg, run_dir=tmp_path / "full")
    try:
        full.train()
        p_full = _params(full)
        assert full.global_step == 768 and full.update_idx == 6
    finally:
        full.close()

    split_dir = tmp_path / "split"
    first = Trainer(cfg, run_dir=split_dir)
    try:
        first.train(stop_at_step=3 * 128)
        assert first.global_step == 384 and first.update_idx == 3
        p_stop = _params(first)
    finally:
        first.close()
    assert load_checkpoint(split_dir / CHECKPOINT)["global_step"] == 384

    resumed = Trainer(cfg, run_dir=split_dir, resume=True)
    try:
        assert resumed.global_step == 384 and resumed.update_idx == 3
        assert all(torch.equal(p_stop[k], v) for k, v in _params(resumed).items())
        resumed.train()
        p_res = _params(resumed)
    finally:
        resumed.close()

    assert p_full.keys() == p_res.keys()
    for k in p_full:
        assert torch.equal(p_full[k], p_res[k]), k
    # Training moved the weights after the interruption (so equality is not trivial).
    assert any(not torch.equal(p_stop[k], p_full[k]) for k in p_full)

    for name, n_rows in (("metrics.csv", 6), ("eval.csv", 3)):
        a = read_csv(tmp_path / "full" / name)
        b = read_csv(split_dir / name)
        assert len(a) == len(b) == n_rows, name
        assert [r["step"] for r in a] == [r["step"] for r in b]
        for ra, rb in zip(a, b):
            assert rows_equal(ra, rb, ignore=("train/steps_per_s",)), (name, ra, rb)
    if variant == "ff_rnd":
        assert "rnd/loss" in read_csv(split_dir / "metrics.csv")[0]

    ck_full = load_checkpoint(tmp_path / "full" / CHECKPOINT)
    ck_res = load_checkpoint(split_dir / CHECKPOINT)
    assert ck_full["global_step"] == ck_res["global_step"] == 768
    assert (ck_full["visits"]["counts"] == ck_res["visits"]["counts"]).all()
    assert (ck_full["visits"]["first_visit"] == ck_res["visits"]["first_visit"]).all()


def test_keyboard_interrupt_mid_rollout_resumes_exactly(tmp_path, overrides):
    """Ctrl-C in the middle of a rollout, then --resume, must equal the unbroken run (the
    trainer's contract: "as an interruption would" stop, at an update boundary)."""
    cfg = build_config(overrides=overrides("total_steps=768", "env.max_episode_steps=20"))
    full = Trainer(cfg, run_dir=tmp_path / "full")
    try:
        full.train()
        p_full = _params(full)
    finally:
        full.close()

    split_dir = tmp_path / "split"
    first = Trainer(cfg, run_dir=split_dir)
    step, calls = first.envs.step, [0]

    def interrupted_step(actions):
        calls[0] += 1
        if calls[0] == 3 * 32 + 11:  # a real Ctrl-C at step 11 of the 4th rollout
            os.kill(os.getpid(), signal.SIGINT)
        return step(actions)

    first.envs.step = interrupted_step
    try:
        with pytest.raises(KeyboardInterrupt):
            first.train()
    finally:
        first.close()

    resumed = Trainer(cfg, run_dir=split_dir, resume=True)
    try:
        resumed.train()
        p_res = _params(resumed)
        assert resumed.global_step == 768
    finally:
        resumed.close()
    assert [r["step"] for r in read_csv(split_dir / "metrics.csv")] == [
        128 * k for k in range(1, 7)
    ]
    for k in p_full:
        assert torch.equal(p_full[k], p_res[k]), k


def test_corrupt_checkpoint_gives_checkpoint_error(tmp_path, overrides):
    cfg = build_config(overrides=overrides("total_steps=256", "ppo.epochs=1"))
    run_dir = tmp_path / "run"
    tr = Trainer(cfg, run_dir=run_dir)
    try:
        tr.train()
    finally:
        tr.close()
    path = run_dir / CHECKPOINT
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError) as info:
        Trainer(cfg, run_dir=run_dir, resume=True)
    assert "corrupt" in str(info.value)
    assert str(path) in str(info.value)


def test_missing_checkpoint_on_resume(tmp_path, overrides):
    cfg = build_config(overrides=overrides())
    with pytest.raises(CheckpointError) as info:
        Trainer(cfg, run_dir=tmp_path / "empty", resume=True)
    assert "no checkpoint" in str(info.value)


def test_existing_run_dir_without_resume_refuses(tmp_path, overrides):
    cfg = build_config(overrides=overrides("total_steps=128", "ppo.epochs=1"))
    run_dir = tmp_path / "run"
    tr = Trainer(cfg, run_dir=run_dir)
    try:
        tr.train()
    finally:
        tr.close()
    before = (run_dir / "metrics.csv").read_text()
    with pytest.raises(ExplabError) as info:
        Trainer(cfg, run_dir=run_dir)
    assert "--resume" in str(info.value)
    assert (run_dir / "metrics.csv").read_text() == before  # nothing was overwritten
