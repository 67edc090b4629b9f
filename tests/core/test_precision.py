"""precision=bf16: the bonuses match fp32 within what was measured, the learner keeps fp32
weights and state, it still learns, and a device without bf16 units falls back in one line."""

from __future__ import annotations

import sys

import pytest
import torch
from conftest import tiny_overrides
from helpers import REPO

from explab.config import build_config
from explab.core import precision as prec
from explab.core.precision import Precision, fp32_out
from explab.errors import ConfigError
from explab.training import Trainer

BENCH = REPO / "benchmarks" / "diagnoses"


@pytest.fixture()
def bf16_units(monkeypatch):
    """bf16 on, whatever the CPU: autocast emulates it where there are no units, slower but
    with the same rounding, so the numbers tested hold on any machine."""
    monkeypatch.setattr(prec, "bf16_supported", lambda device_type="cpu": True)


def test_an_unknown_precision_is_one_config_error():
    with pytest.raises(ConfigError, match="precision"):
        build_config(overrides=["precision=fp16"])


def test_fp32_out_runs_the_last_layer_in_fp32_under_autocast():
    torch.manual_seed(0)
    net = torch.nn.Sequential(torch.nn.Linear(8, 16), torch.nn.ReLU(), torch.nn.Linear(16, 4))
    x = torch.randn(5, 8)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        plain, kept = net(x), fp32_out(net, x)
    assert plain.dtype == torch.bfloat16 and kept.dtype == torch.float32
    assert torch.equal(fp32_out(net, x), net(x))  # outside autocast: the same bits


def test_a_cpu_without_bf16_units_runs_fp32_and_says_so_once(tmp_path, monkeypatch):
    monkeypatch.setattr(prec, "bf16_supported", lambda device_type="cpu": False)
    p = Precision("bf16")
    assert p.active == "fp32" and not p.bf16 and "no bfloat16 units" in p.note
    cfg = build_config(overrides=tiny_overrides(tmp_path, "name=fallback", "precision=bf16",
                                                "total_steps=256"))
    trainer = Trainer(cfg)
    try:
        assert trainer.learner.amp.active == "fp32"
        trainer.train()
    finally:
        trainer.close()
    log = (trainer.run_dir / "log.txt").read_text()
    assert log.count("no bfloat16 units") == 1
    # what it computed is the fp32 run's, bit for bit
    ref = build_config(overrides=tiny_overrides(tmp_path, "name=ref", "total_steps=256"))
    other = Trainer(ref)
    try:
        other.train()
    finally:
        other.close()
    a = torch.load(trainer.run_dir / "checkpoints" / "latest.pt", weights_only=False)["learner"]["policy"]
    b = torch.load(other.run_dir / "checkpoints" / "latest.pt", weights_only=False)["learner"]["policy"]
    assert all(torch.equal(a[k], b[k]) for k in a)


@pytest.fixture()
def agreement(monkeypatch):
    monkeypatch.syspath_prepend(str(BENCH))
    import bf16_agreement as module

    yield module
    sys.modules.pop("bf16_agreement", None)


@pytest.mark.parametrize("method", ["rnd", "icm", "sgem", "ec"])
def test_each_bonus_under_bf16_matches_fp32(method, agreement, bf16_units):
    """Measured (benchmarks/diagnoses/bf16_agreement.py --world minigrid, 5 passes, seed 0): median
    error 0.05-0.21 %, 99th percentile 0.33-1.91 %, rank correlation >= 0.9997, ICM's
    novel/familiar 2.39 both ways, RND's 39.5 and 39.4; on ViZDoom frames see
    docs/performance.md. The bounds are 5x the worst measured. EC scores in fp32 by design
    (its memory's insertions turn on a threshold), so its bonus is the same bits."""
    from explab.experiments.health import build_method, minigrid_world

    world = minigrid_world(seed=0)
    r = agreement.agreement(build_method(world, method), world, passes=5)
    if method == "ec":
        assert r["median_err"] == 0 and r["p99_err"] == 0
        return
    assert 0 < r["median_err"] < 0.011, r  # > 0: bf16 did run
    assert r["p99_err"] < 0.10, r
    assert r["rank_corr"] > 0.998, r
    assert abs(r["ratio_bf16"] / r["ratio_fp32"] - 1) < 0.02, r


def _one_update(tmp_path, name: str, algo: str, *extra: str) -> dict[str, torch.Tensor]:
    keys = [f"algo={algo}", "model.core=lstm", "total_steps=128", "a2c.num_steps=32", *extra]
    cfg = build_config(overrides=tiny_overrides(tmp_path, f"name={name}", *keys))
    trainer = Trainer(cfg)
    try:
        trainer.train()
        learner = trainer.learner
        assert all(p.dtype == torch.float32 for p in learner.policy.parameters())
        state = learner.optimizer.state_dict()["state"]
        assert all(v.dtype == torch.float32 for s in state.values() for v in s.values()
                   if torch.is_tensor(v) and v.is_floating_point())
        return {k: v.clone() for k, v in learner.policy.state_dict().items()}
    finally:
        trainer.close()


@pytest.mark.parametrize("algo", ["a2c", "ppo"])
def test_the_learner_under_bf16_keeps_fp32_weights_and_takes_nearly_the_fp32_step(
        tmp_path, algo, bf16_units):
    start = _one_update(tmp_path, "start", algo, "a2c.lr=0", "ppo.lr=0")
    fp32 = _one_update(tmp_path, "fp32", algo)
    bf16 = _one_update(tmp_path, "bf16", algo, "precision=bf16")
    step32 = torch.cat([(fp32[k] - start[k]).flatten() for k in start])
    step16 = torch.cat([(bf16[k] - start[k]).flatten() for k in start])
    assert step32.norm() > 0 and not torch.equal(step16, step32)  # bf16 ran, and it is not fp32
    cos = torch.nn.functional.cosine_similarity(step32, step16, dim=0)
    assert cos > 0.95, float(cos)


def test_sgem_carries_an_fp32_belief_and_resumes_in_fp32(tmp_path, bf16_units):
    keys = ["algo=a2c", "model.core=lstm", "a2c.num_steps=16", "intrinsic.method=sgem",
            "intrinsic.sgem.lstm_hidden=16", "intrinsic.sgem.z_dim=8", "intrinsic.sgem.decoder_hidden=[16]",
            "intrinsic.sgem.target_hidden=[16]", "intrinsic.sgem.target_dim=8", "total_steps=128",
            "checkpoint_every_steps=64", "precision=bf16"]
    cfg = build_config(overrides=tiny_overrides(tmp_path, "name=sgem", *keys))
    trainer = Trainer(cfg)
    try:
        trainer.train()
        st = trainer.intrinsic.env_state
        assert st.h.dtype == torch.float32 and st.c.dtype == torch.float32
    finally:
        trainer.close()
    # the same run goes on in fp32 from its bf16 checkpoint
    again = build_config(overrides=tiny_overrides(tmp_path, "name=sgem2", *keys[:-1]))
    t2 = Trainer(again)
    try:
        t2.intrinsic.load_state_dict(trainer.intrinsic.state_dict())
        t2.train()
    finally:
        t2.close()


@pytest.mark.slow
def test_ppo_under_bf16_solves_empty_5x5(tmp_path, bf16_units):
    """test_learning's PPO case, under bf16: the same bar (0.9; a random policy scores ~0.3)."""
    from helpers import LEARNING_OVERRIDES as OVERRIDES

    cfg = build_config(overrides=[*OVERRIDES, "precision=bf16", f"run_root={tmp_path}", "name=bf16"])
    trainer = Trainer(cfg)
    try:
        assert trainer.learner.amp.bf16
        assert trainer.train()["eval/return"] >= 0.9
    finally:
        trainer.close()
