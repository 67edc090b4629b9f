"""Config errors name the key and what it accepts; valid overrides apply with their types."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from explab.config import Config, build_config
from explab.errors import ConfigError, ExplabError
from explab.intrinsic import make_intrinsic


def _err(overrides=None, file=None) -> str:
    with pytest.raises(ConfigError) as info:
        build_config(overrides=overrides, file=file)
    return str(info.value)


def test_config_error_is_an_explab_error():
    assert issubclass(ConfigError, ExplabError)


def test_unknown_key_names_it_and_suggests_close_match():
    msg = _err(["ppo.lrr=1"])
    assert "'ppo.lrr'" in msg
    assert "'ppo.lr'" in msg
    assert "Did you mean" in msg


def test_unknown_top_level_key():
    msg = _err(["sed=3"])
    assert "'sed'" in msg and "'seed'" in msg


def test_wrong_type_names_key():
    msg = _err(["ppo.lr=abc"])
    assert "ppo.lr" in msg and "abc" in msg and "float" in msg
    assert "env.num_envs" in _err(["env.num_envs=2.5"])
    assert "progress" in _err(["progress=maybe"])


def test_bad_choice_lists_choices():
    msg = _err(["minigrid.obs=foo"])
    assert "minigrid.obs" in msg and "foo" in msg
    for choice in ("symbolic", "rgb", "full", "full_rgb"):
        assert choice in msg


def test_unknown_env_id_names_it_and_points_to_list():
    msg = _err(["env.id=minigrid:MiniGrid-Nope-v0"])
    assert "minigrid:MiniGrid-Nope-v0" in msg
    assert "explab list" in msg


def test_env_id_typo_suggests_real_id():
    msg = _err(["env.id=minigrid:MiniGrid-Empty-5x5-v1"])
    assert "minigrid:MiniGrid-Empty-5x5-v0" in msg


def test_yaml_file_unknown_nested_key(tmp_path):
    path = tmp_path / "cfg.yaml"
    path.write_text("ppo:\n  lr: 0.001\n  clip_coeff: 0.1\n")
    msg = _err(file=path)
    assert "'ppo.clip_coeff'" in msg
    assert "'ppo.clip_coef'" in msg


def test_yaml_file_missing_and_invalid(tmp_path):
    assert "does not exist" in _err(file=tmp_path / "nope.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("ppo: [unclosed\n")
    assert "not valid YAML" in _err(file=bad)


def test_valid_overrides_apply_with_types(tmp_path):
    cfg = build_config(
        overrides=[
            "ppo.lr=1e-3",
            "minigrid.layout_seed=none",
            "model.hidden=[32,32]",
            "env.num_envs=16",
            "ppo.num_minibatches=8",
            "ppo.anneal_lr=false",
            "total_steps=1_000",
            "ppo.target_kl=0.02",
        ]
    )
    assert isinstance(cfg, Config)
    assert isinstance(cfg.ppo.lr, float) and cfg.ppo.lr == 0.001
    assert cfg.minigrid.layout_seed is None
    assert cfg.model.hidden == [32, 32] and all(type(h) is int for h in cfg.model.hidden)
    assert cfg.env.num_envs == 16 and type(cfg.env.num_envs) is int
    assert cfg.ppo.anneal_lr is False
    assert cfg.total_steps == 1000 and type(cfg.total_steps) is int
    assert cfg.ppo.target_kl == pytest.approx(0.02)
    # Untouched keys keep their defaults.
    assert cfg.ppo.gamma == Config().ppo.gamma


def test_file_then_overrides_precedence(tmp_path):
    path = tmp_path / "cfg.yaml"
    path.write_text("ppo:\n  lr: 0.01\n  gamma: 0.9\nminigrid:\n  obs: rgb\n")
    cfg = build_config(
        preset={"ppo": {"lr": 0.5, "epochs": 2}}, file=path, overrides=["ppo.lr=0.002"]
    )
    assert cfg.ppo.lr == pytest.approx(0.002)  # override beats file beats preset
    assert cfg.ppo.gamma == pytest.approx(0.9)  # from file
    assert cfg.ppo.epochs == 2  # from preset, kept by the merge
    assert cfg.minigrid.obs == "rgb"


def test_config_roundtrip_through_dict():
    cfg = build_config(overrides=["model.hidden=[16]", "minigrid.layout_seed=none"])
    assert Config.from_dict(cfg.to_dict()) == cfg


def test_cross_key_validation():
    assert "ppo.num_minibatches" in _err(
        ["env.num_envs=3", "ppo.num_steps=5", "ppo.num_minibatches=4"]
    )
    msg = _err(["model.core=lstm", "env.num_envs=4", "ppo.num_minibatches=3"])
    assert "ppo.num_minibatches" in msg and "LSTM" in msg
    assert "env.num_envs" in _err(["env.num_envs=0"])


def test_malformed_override():
    assert "key=value" in _err(["ppo.lr"])


def test_unknown_intrinsic_method_suggests_rnd():
    space = gym.spaces.Box(0, 255, (7, 7, 3), np.uint8)
    with pytest.raises(ConfigError) as info:
        make_intrinsic("rdn", space, gym.spaces.Discrete(7), 4, Config().intrinsic)
    msg = str(info.value)
    assert "'rdn'" in msg and "'rnd'" in msg and "intrinsic.method" in msg
    assert make_intrinsic("none", space, gym.spaces.Discrete(7), 4, Config().intrinsic) is None


@pytest.mark.parametrize("text", ["no", "2024-05-01", "0x10"])
def test_string_keys_keep_the_override_text(text):
    # A string-typed key must take the text as typed. Today the override is YAML-parsed first,
    # so 'no'/'on' become bools and '2024-05-01' a date (ConfigError), and '0x10' becomes '16'.
    cfg = build_config(overrides=[f"name={text}"])
    assert cfg.name == text


def test_every_preset_builds() -> None:
    """A preset with a misspelt key or a value out of range fails here, not in a user's run."""
    from explab.experiments.presets import DESCRIPTIONS, PRESETS, get_preset

    for name in PRESETS:
        cfg = build_config(get_preset(name))
        assert cfg.name == name
    assert set(DESCRIPTIONS) == set(PRESETS)


def test_the_tuned_thesis_agent_is_the_thesis_one_with_an_entropy_bonus() -> None:
    """explab's PPO + RND on the thesis's tasks must differ from the thesis's in one setting,
    so that its numbers measure that setting (docs/results.md)."""
    from explab.config import flatten as flat
    from explab.experiments.presets import get_preset

    for task in ("seqrooms", "multiroom-n6", "keycorridor-s5r3"):
        thesis = flat(build_config(get_preset(f"thesis-{task}-rnd")).to_dict())
        tuned = flat(build_config(get_preset(f"thesis-{task}-rnd-tuned")).to_dict())
        assert {k for k in thesis if thesis[k] != tuned[k]} == {"name", "ppo.ent_coef"}
        assert (thesis["ppo.ent_coef"], tuned["ppo.ent_coef"]) == (0.0, 0.01)


@pytest.mark.parametrize(
    ("override", "needle"),
    [
        ("ppo.lr=-1", "'ppo.lr' must be >= 0, got -1"),
        ("ppo.lr=nan", "'ppo.lr' must be >= 0"),
        ("ppo.gamma=1.5", "'ppo.gamma' must lie in [0, 1], got 1.5"),
        ("ppo.clip_coef=0", "'ppo.clip_coef' must be positive"),
        ("ppo.gae_lambda=-0.1", "'ppo.gae_lambda' must lie in [0, 1]"),
        ("ppo.max_grad_norm=0", "'ppo.max_grad_norm' must be positive"),
        ("intrinsic.int_coef=-3", "'intrinsic.int_coef' must be >= 0, got -3"),
        ("intrinsic.gamma=2", "'intrinsic.gamma' must lie in [0, 1]"),
        ("seed=-1", "'seed' must lie in [0, 4294967295]"),
        ("checkpoint_every_steps=-5", "'checkpoint_every_steps' must be >= 0"),
        ("env.max_episode_steps=0", "'env.max_episode_steps' must be positive"),
        ("eval.every_steps=-1", "'eval.every_steps' must be >= 0"),
        ("model.hidden=[32,0]", "every entry of config key 'model.hidden' must be positive"),
        ("model.lstm_hidden=0", "'model.lstm_hidden' must be positive"),
        ("algo=a2c a2c.gamma=1.01", "'a2c.gamma' must lie in [0, 1]"),
        ("algo=a2c a2c.ent_coef=-1", "'a2c.ent_coef' must be >= 0"),
        ("algo=dqn dqn.lr=-1", "'dqn.lr' must be >= 0"),
        ("algo=dqn dqn.eps_decay=1", "'dqn.eps_decay' must lie in (0, 1)"),
        ("algo=dqn dqn.eps_fraction=0", "'dqn.eps_fraction' must lie in (0, 1]"),
        ("intrinsic.method=rnd intrinsic.rnd.obs_clip=0", "'intrinsic.rnd.obs_clip' must be positive"),
        ("intrinsic.method=rnd intrinsic.rnd.lr=-1", "'intrinsic.rnd.lr' must be >= 0"),
        ("intrinsic.method=icm intrinsic.icm.eta=-1", "'intrinsic.icm.eta' must be >= 0"),
        ("intrinsic.method=icm intrinsic.icm.hidden=[0]", "'intrinsic.icm.hidden' must be positive"),
    ],
)
def test_out_of_range_values_are_one_line_naming_key_and_range(override, needle):
    assert needle in _err(override.split())


def test_ddpg_ranges_name_the_key():
    base = ["env.id=gym:Pendulum-v1", "algo=ddpg"]
    assert "'ddpg.gamma' must lie in [0, 1]" in _err([*base, "ddpg.gamma=1.5"])
    assert "'ddpg.tau' must lie in (0, 1]" in _err([*base, "ddpg.tau=0"])
    assert "'ddpg.hidden' must be positive" in _err([*base, "ddpg.hidden=[64, -1]"])


def test_check_range_is_the_shared_helper_for_new_components():
    from explab.config import check_range

    check_range({"mine.x": 0.5, "mine.unset": None}, 0, 1)
    with pytest.raises(ConfigError, match=r"'mine.x' must lie in \(0, 1\), got 1 \(a fraction\)"):
        check_range({"mine.x": 1}, 0, 1, low_open=True, high_open=True, hint="a fraction")
    with pytest.raises(ConfigError, match="'mine.n' must be <= 3"):
        check_range({"mine.n": 4}, high=3)
