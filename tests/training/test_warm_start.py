"""init_from: a new run starts from another run's weights, with everything else fresh."""

from __future__ import annotations

import shutil

import pytest
import torch
from conftest import tiny_overrides

from explab.config import build_config, load_yaml
from explab.errors import CheckpointError, ExplabError
from explab.training import Trainer
from explab.training.checkpoint import load_checkpoint
from explab.training.trainer import CHECKPOINT

RND = ("intrinsic.method=rnd", "intrinsic.int_coef=0.5")


def _train(cfg, run_dir, **kw) -> None:
    with Trainer(cfg, run_dir=run_dir) as tr:
        tr.train(**kw)


@pytest.fixture(scope="module")
def source(tmp_path_factory):
    """A short PPO + RND run whose weights have moved from their initial values."""
    root = tmp_path_factory.mktemp("source")
    cfg = build_config(overrides=tiny_overrides(root, *RND, "total_steps=256", "seed=3"))
    _train(cfg, root / "src")
    return root / "src"


def _same(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def test_weights_are_the_sources_and_the_rest_is_fresh(tmp_path, overrides, source):
    ck = load_checkpoint(source / CHECKPOINT)
    cfg = build_config(overrides=overrides(*RND, "total_steps=256", f"init_from={source}"))
    plain = Trainer(build_config(overrides=overrides(*RND, "total_steps=256")), run_dir=tmp_path / "plain")
    tr = Trainer(cfg, run_dir=tmp_path / "warm")
    try:
        assert _same(tr.policy.state_dict(), ck["learner"]["policy"])
        assert not _same(plain.policy.state_dict(), ck["learner"]["policy"])
        rnd = tr.intrinsic
        assert _same(rnd.predictor.state_dict(), ck["intrinsic"]["predictor"])
        assert _same(rnd.target.state_dict(), ck["intrinsic"]["target"])
        assert torch.equal(rnd.obs_rms.mean, ck["intrinsic"]["obs_rms"]["mean"])
        assert rnd.obs_rms.count == ck["intrinsic"]["obs_rms"]["count"] > 1
        # Fresh optimisers (no Adam moments, no step count), counters and RNG streams.
        assert tr.learner.optimizer.state_dict()["state"] == {}
        assert rnd.optimizer.state_dict()["state"] == {}
        assert ck["learner"]["optimizer"]["state"] != {}
        assert tr.global_step == tr.update_idx == 0 and not tr.warmed_up
        assert rnd.rng.bit_generator.state == plain.intrinsic.rng.bit_generator.state
        assert torch.equal(tr.obs, plain.obs)
        log = (tmp_path / "warm" / "log.txt").read_text()
        assert "warm start from" in log and str((source / CHECKPOINT).resolve()) in log
        assert "policy" in log and "predictor" in log
        assert load_yaml(tmp_path / "warm" / "config.yaml")["init_from"] == str(source)
    finally:
        tr.close()
        plain.close()


def test_dqn_warm_start_takes_both_networks_and_an_empty_replay(tmp_path):
    base = ["algo=dqn", "env.id=gym:CartPole-v1", "env.num_envs=2", "model.hidden=[8]",
            "dqn.num_steps=8", "dqn.learning_starts=0", "dqn.batch_size=8",
            "dqn.target_update_every=16", "eval.every_steps=0", "checkpoint_every_steps=0",
            "progress=false", "tensorboard=false", f"run_root={tmp_path}"]
    _train(build_config(overrides=[*base, "total_steps=64"]), tmp_path / "src")
    ck = load_checkpoint(tmp_path / "src" / CHECKPOINT)
    # A checkpoint file works as well as a run directory.
    cfg = build_config(overrides=[*base, "total_steps=64", f"init_from={tmp_path / 'src' / CHECKPOINT}"])
    with Trainer(cfg, run_dir=tmp_path / "warm") as tr:
        assert _same(tr.learner.q.state_dict(), ck["learner"]["q"])
        assert _same(tr.learner.target.state_dict(), ck["learner"]["target"])
        assert len(tr.learner.replay) == 0 and tr.learner.env_steps == 0
        assert tr.learner.epsilon == cfg.dqn.eps_start


def test_missing_or_corrupt_source_is_one_clear_error(tmp_path, overrides, source):
    with pytest.raises(CheckpointError) as info:
        Trainer(build_config(overrides=overrides(f"init_from={tmp_path / 'nowhere'}")), run_dir=tmp_path / "a")
    msg = str(info.value)
    assert "init_from" in msg and "nowhere" in msg and "no checkpoint" in msg
    bad = tmp_path / "bad.pt"
    data = (source / CHECKPOINT).read_bytes()
    bad.write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError) as info:
        Trainer(build_config(overrides=overrides(f"init_from={bad}")), run_dir=tmp_path / "b")
    assert "init_from" in str(info.value) and "corrupt" in str(info.value) and str(bad) in str(info.value)
    assert not (tmp_path / "a").exists() and not (tmp_path / "b" / "config.yaml").exists()


@pytest.mark.parametrize("change, names", [
    ("model.hidden=[16]", "learner.policy"),
    ("intrinsic.rnd.embed_dim=8", "intrinsic.target"),
])
def test_shape_mismatch_names_both_runs_and_the_tensor(tmp_path, overrides, source, change, names):
    cfg = build_config(overrides=overrides(*RND, change, f"init_from={source}"))
    with pytest.raises(ExplabError) as info:
        Trainer(cfg, run_dir=tmp_path / "new")
    msg = str(info.value)
    assert str((source / CHECKPOINT).resolve()) in msg and str(tmp_path / "new") in msg
    assert names in msg and "shape" in msg, msg


def test_other_algo_or_method_is_refused(tmp_path, overrides, source):
    with pytest.raises(ExplabError, match="algo=ppo"):
        Trainer(build_config(overrides=overrides("algo=a2c", f"init_from={source}")), run_dir=tmp_path / "a")
    with pytest.raises(ExplabError, match="intrinsic.method=rnd"):
        Trainer(build_config(overrides=overrides("intrinsic.method=icm", f"init_from={source}")),
                run_dir=tmp_path / "b")


def test_resume_of_a_warm_started_run_is_exact(tmp_path, overrides, source):
    copy = tmp_path / "source"
    shutil.copytree(source, copy)
    cfg = build_config(overrides=overrides(
        *RND, "total_steps=384", "checkpoint_every_steps=128", "env.max_episode_steps=20",
        f"init_from={copy}"))

    def params(tr: Trainer) -> dict[str, torch.Tensor]:
        return {k: v.detach().clone() for k, v in tr.policy.state_dict().items()}

    with Trainer(cfg, run_dir=tmp_path / "full") as full:
        full.train()
        p_full = params(full)
    _train(cfg, tmp_path / "split", stop_at_step=128)
    shutil.rmtree(copy)  # a resume never reads init_from again: the run has its weights
    with Trainer(cfg, run_dir=tmp_path / "split", resume=True) as resumed:
        resumed.train()
        p_res = params(resumed)
        rnd_res = resumed.intrinsic.predictor.state_dict()
    assert _same(p_full, p_res)
    ck = load_checkpoint(tmp_path / "full" / CHECKPOINT)
    assert _same(ck["intrinsic"]["predictor"], rnd_res)
    assert (tmp_path / "split" / "log.txt").read_text().count("warm start from") == 1


@pytest.mark.parametrize(("method", "extra"), [
    ("counts", ()), ("counts", ("intrinsic.counts.mode=episodic",)), ("noveld", ()), ("e3b", ()),
    ("ride", ()), ("ngu", ())])
def test_a_bonus_warm_starts_from_weights_and_normalisers_only(method, extra):
    """Issue 48's bonuses: each warm key is an entry of the state, and none is an optimiser,
    an RNG or per-episode state (episodic counts, covariances, memories)."""
    import gymnasium as gym
    import numpy as np

    from explab.intrinsic import make_intrinsic

    cfg = build_config(overrides=[f"intrinsic.method={method}", "env.num_envs=2", *extra])
    made = make_intrinsic(method, gym.spaces.Box(-1.0, 1.0, (4,), np.float32), gym.spaces.Discrete(3), 2,
                          cfg.intrinsic)
    state = made.state_dict()
    assert made.warm_keys and set(made.warm_keys) <= set(state)
    fresh = ("optimizer", "rng", "episodes", "cov_inv", "memory", "sizes", "begun", "counts")
    assert not [k for k in made.warm_keys if any(f in k for f in fresh)]
