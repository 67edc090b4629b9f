"""minigrid.features=thesis_cnn: the RND thesis's fixed CNN between the pixels and the agents."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from helpers import assert_resume_matches, state_of, trained
from torch import nn

from explab.config import build_config
from explab.envs import get_suite
from explab.envs.minigrid.features import FrozenFeatures, ThesisCNN
from explab.errors import ConfigError, ExplabError
from explab.nets.encoders import FlatEncoder
from explab.training import Trainer

ENV = ("env.id=minigrid:MiniGrid-Empty-5x5-v0", "minigrid.obs=rgb", "minigrid.layout_seed=1")
FEAT = (*ENV, "minigrid.features=thesis_cnn")


def _cfg(*extra: str):
    return build_config(overrides=["env.num_envs=3", "env.max_episode_steps=6", *extra])


def test_network_is_appendix_a11_and_frozen():
    net = ThesisCNN((56, 56, 3), seed=0)
    convs = [m for m in net.net if isinstance(m, nn.Conv2d)]
    assert [(c.in_channels, c.out_channels, c.kernel_size, c.stride) for c in convs] == [
        (3, 32, (8, 8), (4, 4)), (32, 64, (4, 4), (2, 2))]
    assert [type(m) for m in net.net] == [nn.Conv2d, nn.ReLU, nn.Conv2d, nn.ReLU, nn.Flatten]
    assert not any(p.requires_grad for p in net.parameters())
    # 56 -> 13 -> 5: 64 * 5 * 5 features.
    x = np.random.default_rng(0).integers(0, 256, (2, 56, 56, 3), dtype=np.uint8)
    out = net.features(x)
    assert out.shape == (2, net.out_dim) == (2, 1600) and out.dtype == np.float32
    # The pixels are scaled to [0, 1] before the convs.
    t = torch.from_numpy(x).permute(0, 3, 1, 2).float() / 255.0
    ref = torch.relu(convs[1](torch.relu(convs[0](t)))).flatten(1)
    assert np.allclose(out, ref.numpy(), atol=1e-6)


def test_weights_come_from_their_own_seed_not_the_global_rng():
    torch.manual_seed(123)
    before = torch.random.get_rng_state()
    a, b, c = ThesisCNN((56, 56, 3), 7), ThesisCNN((56, 56, 3), 7), ThesisCNN((56, 56, 3), 8)
    assert torch.equal(torch.random.get_rng_state(), before)  # building one draws nothing
    sa, sb, sc = a.state_dict(), b.state_dict(), c.state_dict()
    assert all(torch.equal(sa[k], sb[k]) for k in sa)
    assert not torch.equal(sa["net.0.weight"], sc["net.0.weight"])
    # PyTorch's default conv init: weights and biases within +-1/sqrt(fan_in).
    for name, fan_in in (("net.0", 3 * 64), ("net.2", 32 * 16)):
        bound = 1 / fan_in ** 0.5
        assert sa[f"{name}.weight"].abs().max() <= bound and sa[f"{name}.bias"].abs().max() <= bound


def test_features_need_pixels():
    with pytest.raises(ConfigError) as info:
        _cfg("env.id=minigrid:MiniGrid-Empty-5x5-v0", "minigrid.features=thesis_cnn")
    msg = str(info.value)
    assert "minigrid.features" in msg and "minigrid.obs=rgb" in msg and "symbolic" in msg


def test_vector_env_maps_obs_and_final_obs_and_passes_calls_through():
    cfg = _cfg(*FEAT, "seed=5")
    suite = get_suite(cfg)
    envs = suite.make_vector_env(cfg, 3)
    plain_cfg = _cfg(*ENV, "seed=5")
    plain = get_suite(plain_cfg).make_vector_env(plain_cfg, 3)
    try:
        assert isinstance(envs, FrozenFeatures)
        assert envs.single_observation_space.shape == (1600,)
        assert envs.single_observation_space.dtype == np.float32
        assert not suite.pixels(cfg) and get_suite(plain_cfg).pixels(plain_cfg)
        net = ThesisCNN((56, 56, 3), seed=5)  # features_seed unset: the run's seed
        obs, _ = envs.reset(seed=0)
        px, _ = plain.reset(seed=0)
        assert np.array_equal(obs, net.features(px))
        rng = np.random.default_rng(0)
        finals = 0
        for _ in range(8):  # episodes of 6 steps: every env truncates once
            a = rng.integers(3, size=3)
            obs, _, term, trunc, info = envs.step(a)
            px, _, term2, trunc2, pinfo = plain.step(a)
            assert np.array_equal(term, term2) and np.array_equal(trunc, trunc2)
            assert np.array_equal(obs, net.features(px))
            for i in np.flatnonzero(term | trunc):
                assert np.array_equal(info["final_obs"][i], net.features(pinfo["final_obs"][i][None])[0])
                assert np.array_equal(info["final_info"]["agent_pos"][i], pinfo["final_info"]["agent_pos"][i])
                finals += 1
        assert finals >= 3
        assert len(envs.call("layout")) == 3 and len(envs.get_attr("state")) == 3
        envs.set_attr("state", plain.get_attr("state"))
        assert get_suite(cfg).probe(cfg, envs) is not None
    finally:
        envs.close()
        plain.close()


def test_features_seed_key_and_single_env():
    cfg = _cfg(*FEAT, "seed=5", "minigrid.features_seed=9")
    envs = get_suite(cfg).make_vector_env(cfg, 1)
    env = get_suite(cfg).make_env(cfg)
    try:
        ref = ThesisCNN((56, 56, 3), seed=9).state_dict()
        assert all(torch.equal(envs.net.state_dict()[k], ref[k]) for k in ref)
        one, _ = env.reset(seed=3)
        many, _ = envs.reset(seed=3)
        assert env.observation_space == envs.single_observation_space
        assert np.allclose(one, many[0], atol=1e-6)  # minigrid's renderer vs the atlas: same pixels
    finally:
        envs.close()
        env.close()


def test_agents_see_flat_features(tmp_path, overrides):
    cfg = build_config(overrides=overrides(*FEAT, "intrinsic.method=rnd"))
    with Trainer(cfg, run_dir=tmp_path / "a") as tr:
        assert tr.obs.shape == (4, 1600) and tr.obs.dtype == torch.float32
        assert isinstance(tr.learner.policy.encoder, FlatEncoder)
        assert not tr.intrinsic.target.image and not tr.intrinsic.predictor.image
        # The evaluator's envs are built from the same config: the same network.
        a, b = tr.envs.net.state_dict(), tr.evaluator.envs.net.state_dict()
        assert all(torch.equal(a[k], b[k]) for k in a)
        tr.save()
    # A warm start must see through the same network: another seed draws another one.
    other = build_config(overrides=overrides(*FEAT, "intrinsic.method=rnd", "seed=1",
                                             f"init_from={tmp_path / 'a'}"))
    with pytest.raises(ExplabError, match="minigrid.features_seed"):
        Trainer(other, run_dir=tmp_path / "b")


def test_resume_with_features_is_exact(tmp_path, overrides):
    cfg = build_config(overrides=overrides(
        *FEAT, "intrinsic.method=rnd", "total_steps=384", "checkpoint_every_steps=128",
        "env.max_episode_steps=20"))

    def on_resume(tr: Trainer) -> None:
        assert tr.global_step == 128 and tr.obs.shape == (4, 1600)

    p_full, _ = assert_resume_matches(cfg, tmp_path, 128, on_resume=on_resume)
    p_stop = trained(cfg, tmp_path / "stopped", stop_at=128, then=state_of)
    assert any(not torch.equal(p_stop[k], p_full[k]) for k in p_full)
