"""A fast path must change no learning result: same seed, same losses and weights."""

from __future__ import annotations

import torch

from explab.config import build_config
from explab.training import Trainer


def _train(overrides, run_dir, *extra):
    cfg = build_config(overrides=overrides("minigrid.obs=rgb", "total_steps=256", "intrinsic.method=rnd",
                                           "intrinsic.int_coef=0.5", *extra))
    with Trainer(cfg, run_dir=run_dir) as tr:
        tr.warmup()
        losses = []
        for _ in range(2):
            s0 = tr.state
            tr.collect()
            losses.append(tr.learn(s0))
            tr.update_idx += 1
        return losses, {k: v.clone() for k, v in tr.policy.state_dict().items()}


def test_atlas_pixels_train_exactly_like_minigrid_rendering(overrides, tmp_path):
    fast_losses, fast_params = _train(overrides, tmp_path / "a", "minigrid.render=atlas")
    slow_losses, slow_params = _train(overrides, tmp_path / "b", "minigrid.render=minigrid")
    for fast, slow in zip(fast_losses, slow_losses):
        for key in ("loss/pg", "loss/v_ext", "rnd/loss"):
            assert abs(fast[key] - slow[key]) <= 1e-6 * max(1.0, abs(slow[key])), key
    for key in slow_params:
        torch.testing.assert_close(fast_params[key], slow_params[key], rtol=0, atol=0)


def test_rnd_subset_update_equals_the_masked_full_batch():
    """Running only the kept fraction gives the gradient of Burda's masked full-batch loss."""
    import copy

    import gymnasium as gym
    import numpy as np

    from explab.intrinsic.rnd import RND, RNDConfig

    torch.manual_seed(0)
    rnd = RND(gym.spaces.Box(0, 255, (7, 7, 3), np.uint8), gym.spaces.Discrete(7), 4, RNDConfig(hidden=[32], update_proportion=1.0))
    obs = torch.randint(0, 10, (64, 7, 7, 3), dtype=torch.uint8)
    rnd.warmup(obs)
    keep = torch.rand(64) < 0.25
    assert 0 < int(keep.sum()) < 64

    full = copy.deepcopy(rnd)
    err = full._error(obs)
    ((err * keep.float()).sum() / keep.float().sum()).backward()
    rnd._error(obs[keep]).mean().backward()
    for fast, ref in zip(rnd.predictor.parameters(), full.predictor.parameters()):
        torch.testing.assert_close(fast.grad, ref.grad, rtol=1e-5, atol=1e-7)


def test_fused_adam_trains_like_foreach_adam(overrides, tmp_path, monkeypatch):
    from explab.core import optim

    cfg = build_config(overrides=overrides("minigrid.obs=symbolic", "total_steps=256", "intrinsic.method=rnd"))
    tr = Trainer(cfg, run_dir=tmp_path / "init")
    initial = {k: v.clone() for k, v in tr.policy.state_dict().items()}
    tr.close()
    monkeypatch.setattr(optim, "FUSED", True)
    fast_losses, fast_params = _train(overrides, tmp_path / "a", "minigrid.obs=symbolic")
    monkeypatch.setattr(optim, "FUSED", False)
    slow_losses, slow_params = _train(overrides, tmp_path / "b", "minigrid.obs=symbolic")
    for fast, slow in zip(fast_losses, slow_losses):
        for key in ("loss/pg", "loss/v_ext", "loss/v_int", "rnd/loss"):
            assert abs(fast[key] - slow[key]) <= 1e-4 * max(1.0, abs(slow[key])), key
    for key in slow_params:
        torch.testing.assert_close(fast_params[key], slow_params[key], rtol=1e-4, atol=1e-6)
    assert any(not torch.equal(slow_params[k], initial[k]) for k in initial)  # both really trained


def test_split_vectorization_trains_exactly_like_sync(overrides, tmp_path):
    fast_losses, fast_params = _train(overrides, tmp_path / "a", "env.vectorization=split")
    slow_losses, slow_params = _train(overrides, tmp_path / "b", "env.vectorization=sync")
    assert fast_losses == slow_losses
    for key in slow_params:
        torch.testing.assert_close(fast_params[key], slow_params[key], rtol=0, atol=0)
