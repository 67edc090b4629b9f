"""Typed run configuration.

Configs are nested dataclasses so that every key has a type and a default. They are built from a
preset, an optional YAML file and ``key=value`` overrides; every unknown key, wrong type or
unknown choice raises one :class:`ConfigError` that names the key and what it accepts.
"""

from __future__ import annotations

import dataclasses
import difflib
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Union, get_args, get_origin

import yaml

from explab.errors import ConfigError

ObsMode = Literal["symbolic", "rgb", "full", "full_rgb"]


@dataclass
class EnvConfig:
    id: str = "minigrid:MiniGrid-DoorKey-5x5-v0"
    obs: ObsMode = "symbolic"
    # Reset every episode with this seed so the layout never changes (the thesis uses 1).
    # None draws a fresh layout per episode.
    layout_seed: int | None = 1
    num_envs: int = 8
    # "split": a block of envs in this process and one in each of num_workers worker
    # processes, stepped at the same time (explab.envs.workers); "async": Gymnasium's
    # AsyncVectorEnv, a process per env.
    vectorization: Literal["sync", "async", "split"] = "sync"
    # Worker processes for vectorization=split; None: one per usable core beyond the first.
    num_workers: int | None = None
    # "envpool" steps built-in MiniGrid ids in C++ (symbolic only, its own layouts per seed).
    backend: Literal["gymnasium", "envpool"] = "gymnasium"
    # How the rgb view is drawn: "atlas" paints the whole batch from the symbolic view with a
    # tile atlas of minigrid's own tiles (identical pixels, tested); "minigrid" calls its
    # renderer once per env and step. full_rgb always uses minigrid's renderer.
    render: Literal["minigrid", "atlas"] = "atlas"
    max_episode_steps: int | None = None
    tile_size: int = 8


@dataclass
class ModelConfig:
    encoder: Literal["auto", "mlp", "grid_cnn", "pixel_cnn"] = "auto"
    hidden: list[int] = field(default_factory=lambda: [64, 64])
    core: Literal["ff", "lstm"] = "ff"
    lstm_hidden: int = 128


@dataclass
class PPOConfig:
    num_steps: int = 128
    lr: float = 2.5e-4
    anneal_lr: bool = True
    gamma: float = 0.99
    gae_lambda: float = 0.95
    epochs: int = 4
    num_minibatches: int = 4
    clip_coef: float = 0.2
    clip_vloss: bool = True
    ent_coef: float = 0.01
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    norm_adv: bool = True
    target_kl: float | None = None
    # advantage = ext_coef * A_E + int_coef * A_I (Burda et al. 2018)
    ext_coef: float = 1.0
    int_coef: float = 0.0
    int_gamma: float = 0.99


@dataclass
class RNDConfig:
    lr: float = 1e-4
    hidden: list[int] = field(default_factory=lambda: [256, 256])
    embed_dim: int = 128
    # Fraction of each batch the predictor trains on, so it does not overfit too fast.
    update_proportion: float = 0.25
    epochs: int = 4
    num_minibatches: int = 4
    # Random-action steps per environment that initialise the observation normaliser.
    warmup_steps: int = 64
    obs_clip: float = 5.0


@dataclass
class IntrinsicConfig:
    method: str = "none"
    # Divide the bonus by the running std of each environment's discounted intrinsic return.
    normalize: bool = True
    rnd: RNDConfig = field(default_factory=RNDConfig)


@dataclass
class EvalConfig:
    every_steps: int = 20_000
    episodes: int = 50
    num_envs: int = 8
    deterministic: bool = False


@dataclass
class Config:
    name: str = "run"
    seed: int = 0
    total_steps: int = 100_000
    device: str = "cpu"
    torch_threads: int = 1
    run_root: str = "runs"
    checkpoint_every_steps: int = 50_000
    tensorboard: bool = True
    progress: bool = True
    env: EnvConfig = field(default_factory=EnvConfig)
    model: ModelConfig = field(default_factory=ModelConfig)
    ppo: PPOConfig = field(default_factory=PPOConfig)
    intrinsic: IntrinsicConfig = field(default_factory=IntrinsicConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Config:
        return _build(cls, data, prefix="")


def _type_name(tp: Any) -> str:
    origin = get_origin(tp)
    if origin is Literal:
        return " | ".join(repr(a) for a in get_args(tp))
    if origin in (Union, types.UnionType):
        return " | ".join(_type_name(a) for a in get_args(tp))
    if origin is list:
        return f"list[{_type_name(get_args(tp)[0])}]"
    return getattr(tp, "__name__", str(tp))


class _Raw(str):
    """An override's text as typed. It stays text where the key is a string (``name=no``,
    ``name=2024-05-01``) and is read as YAML everywhere else (``model.hidden=[32, 32]``)."""


def _parse_raw(value: _Raw) -> Any:
    try:
        return yaml.safe_load(value) if value.strip() else ""
    except yaml.YAMLError:
        return str(value)


def _coerce(tp: Any, value: Any, key: str) -> Any:
    """Convert ``value`` to ``tp`` or raise a ConfigError naming ``key`` and the expected type."""
    origin = get_origin(tp)
    if isinstance(value, _Raw):
        args = get_args(tp) if origin in (Union, types.UnionType) else (tp,)
        if str in args:
            if type(None) in args and value.strip().lower() in ("none", "null"):
                return None
            return str(value)
        value = _parse_raw(value)
    if origin in (Union, types.UnionType):
        args = get_args(tp)
        is_none = value is None or (isinstance(value, str) and value.lower() in ("none", "null"))
        if is_none and type(None) in args:
            return None
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _coerce(arg, value, key)
            except ConfigError:
                continue
        raise ConfigError(f"config key '{key}': {value!r} is not a {_type_name(tp)}")
    if origin is Literal:
        choices = get_args(tp)
        if value in choices:
            return value
        raise ConfigError(
            f"config key '{key}': {value!r} is not one of {', '.join(map(repr, choices))}"
        )
    if origin is list:
        (inner,) = get_args(tp)
        if isinstance(value, str):
            value = yaml.safe_load(value)
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            value = [value]
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"config key '{key}': {value!r} is not a {_type_name(tp)}")
        return [_coerce(inner, v, key) for v in value]
    if tp is bool:
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.lower() in ("true", "false", "1", "0", "yes", "no"):
            return value.lower() in ("true", "1", "yes")
        raise ConfigError(f"config key '{key}': {value!r} is not a bool (use true or false)")
    if tp is int:
        if isinstance(value, bool):
            raise ConfigError(f"config key '{key}': {value!r} is not an int")
        if isinstance(value, int):
            return value
        if isinstance(value, float) and value.is_integer():
            return int(value)
        if isinstance(value, str):
            try:
                as_float = float(value.replace("_", ""))
            except ValueError:
                as_float = None
            if as_float is not None and as_float.is_integer():
                return int(as_float)
        raise ConfigError(f"config key '{key}': {value!r} is not an int")
    if tp is float:
        if isinstance(value, bool):
            raise ConfigError(f"config key '{key}': {value!r} is not a float")
        if isinstance(value, (int, float)):
            return float(value)
        if isinstance(value, str):
            try:
                return float(value)
            except ValueError:
                pass
        raise ConfigError(f"config key '{key}': {value!r} is not a float")
    if tp is str:
        if isinstance(value, (str, int, float)) and not isinstance(value, bool):
            return str(value)
        raise ConfigError(f"config key '{key}': {value!r} is not a string")
    raise ConfigError(f"config key '{key}': unsupported type {tp!r}")  # pragma: no cover


def _build(cls: type, data: Any, prefix: str) -> Any:
    if not isinstance(data, dict):
        raise ConfigError(f"config key '{prefix.rstrip('.') or '<root>'}' must be a mapping")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = [k for k in data if k not in fields]
    if unknown:
        key = unknown[0]
        close = difflib.get_close_matches(key, fields, n=1)
        hint = f" Did you mean '{prefix}{close[0]}'?" if close else ""
        raise ConfigError(
            f"unknown config key '{prefix}{key}'.{hint} Valid keys here: {', '.join(fields)}"
        )
    kwargs = {}
    for name, value in data.items():
        tp = hints[name]
        if dataclasses.is_dataclass(tp):
            kwargs[name] = _build(tp, value, prefix=f"{prefix}{name}.")
        else:
            kwargs[name] = _coerce(tp, value, f"{prefix}{name}")
    obj = cls(**kwargs)
    return obj


def _deep_merge(base: dict[str, Any], update: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for key, value in update.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _deep_merge(out[key], value)
        else:
            out[key] = value
    return out


def parse_overrides(overrides: list[str]) -> dict[str, Any]:
    """Turn ``["ppo.lr=1e-3", "env.num_envs=16"]`` into a nested dict of raw values."""
    nested: dict[str, Any] = {}
    for item in overrides:
        if "=" not in item:
            raise ConfigError(f"override '{item}' must look like key=value, e.g. ppo.lr=3e-4")
        key, raw = item.split("=", 1)
        parts = key.strip().split(".")
        if not all(parts):
            raise ConfigError(f"override '{item}' has an empty key part")
        value = _Raw(raw)
        node = nested
        for part in parts[:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ConfigError(f"override '{item}' conflicts with an earlier override")
        node[parts[-1]] = value
    return nested


def load_yaml(path: str | Path) -> dict[str, Any]:
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"config file '{path}' does not exist")
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as err:
        raise ConfigError(f"config file '{path}' is not valid YAML: {err}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"config file '{path}' must hold a mapping of keys at the top level")
    return data


def validate(cfg: Config) -> Config:
    """Checks across keys that the types alone cannot express."""
    from explab.envs import check_env_config

    check_env_config(cfg.env)
    positive = {
        "total_steps": cfg.total_steps,
        "env.num_envs": cfg.env.num_envs,
        "ppo.num_steps": cfg.ppo.num_steps,
        "ppo.epochs": cfg.ppo.epochs,
        "ppo.num_minibatches": cfg.ppo.num_minibatches,
        "eval.episodes": cfg.eval.episodes,
        "eval.num_envs": cfg.eval.num_envs,
        "torch_threads": cfg.torch_threads,
    }
    if cfg.env.num_workers is not None:
        positive["env.num_workers"] = cfg.env.num_workers
    for key, value in positive.items():
        if value <= 0:
            raise ConfigError(f"config key '{key}' must be positive, got {value}")
    batch = cfg.env.num_envs * cfg.ppo.num_steps
    if cfg.model.core == "lstm":
        if cfg.env.num_envs % cfg.ppo.num_minibatches:
            raise ConfigError(
                f"config key 'ppo.num_minibatches' ({cfg.ppo.num_minibatches}) must divide "
                f"env.num_envs ({cfg.env.num_envs}) for an LSTM policy, which trains on whole "
                "sequences per environment"
            )
    elif batch % cfg.ppo.num_minibatches:
        raise ConfigError(
            f"config key 'ppo.num_minibatches' ({cfg.ppo.num_minibatches}) must divide the batch "
            f"env.num_envs * ppo.num_steps = {batch}"
        )
    if not 0.0 < cfg.intrinsic.rnd.update_proportion <= 1.0:
        raise ConfigError("config key 'intrinsic.rnd.update_proportion' must lie in (0, 1]")
    return cfg


def build_config(
    preset: dict[str, Any] | None = None,
    file: str | Path | None = None,
    overrides: list[str] | None = None,
) -> Config:
    """Preset, then YAML file, then overrides; each later source wins."""
    data: dict[str, Any] = dict(preset or {})
    if file is not None:
        data = _deep_merge(data, load_yaml(file))
    if overrides:
        data = _deep_merge(data, parse_overrides(overrides))
    return validate(Config.from_dict(data))


def save_config(cfg: Config, path: str | Path) -> None:
    from explab.core.atomic import atomic_write_text

    atomic_write_text(path, yaml.safe_dump(cfg.to_dict(), sort_keys=False))
