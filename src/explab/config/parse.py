"""Config values from text: an override's ``key=value``, a YAML file, a saved run's config,
each coerced to its key's type with one error naming the key; merging, flattening and the
keys a resume may change.

It knows types, not the config's tree (:mod:`explab.config.schema`), so both that tree and
the tools above it build on it.
"""

from __future__ import annotations

import types
from pathlib import Path
from typing import Any, Literal, Union, get_args, get_origin

import yaml

from explab.errors import ConfigError


def type_name(tp: Any) -> str:
    if tp is type(None):
        return "None"
    origin = get_origin(tp)
    if origin is Literal:
        return " | ".join(repr(a) for a in get_args(tp))
    if origin in (Union, types.UnionType):
        return " | ".join(type_name(a) for a in get_args(tp))
    if origin is list:
        return f"list[{type_name(get_args(tp)[0])}]"
    return getattr(tp, "__name__", str(tp))


class Raw(str):
    """An override's text as typed. It stays text where the key is a string (``name=no``,
    ``name=2024-05-01``) and is read as YAML everywhere else (``model.hidden=[32, 32]``)."""


def parse_raw(value: Raw) -> Any:
    try:
        return yaml.safe_load(value) if value.strip() else ""
    except yaml.YAMLError:
        return str(value)


def coerce(tp: Any, value: Any, key: str) -> Any:
    """Convert ``value`` to ``tp`` or raise a ConfigError naming ``key`` and the expected type."""
    origin = get_origin(tp)
    if isinstance(value, Raw):
        args = get_args(tp) if origin in (Union, types.UnionType) else (tp,)
        if str in args:
            if type(None) in args and value.strip().lower() in ("none", "null"):
                return None
            return str(value)
        value = parse_raw(value)
    if origin in (Union, types.UnionType):
        args = get_args(tp)
        is_none = value is None or (isinstance(value, str) and value.lower() in ("none", "null"))
        if is_none and type(None) in args:
            return None
        for arg in args:
            if arg is type(None):
                continue
            try:
                return coerce(arg, value, key)
            except ConfigError:
                continue
        raise ConfigError(f"config key '{key}': {value!r} is not a {type_name(tp)}")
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
        if isinstance(value, (int, float, str)) and not isinstance(value, bool):
            value = [value]
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"config key '{key}': {value!r} is not a {type_name(tp)}")
        return [coerce(inner, v, key) for v in value]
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



def deep_merge(base: dict[str, Any], update: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for key, value in update.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = deep_merge(out[key], value)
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
        value = Raw(raw)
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



#: Keys a resume may change: they leave what is computed alone (total_steps extends the run;
#: every vectorization steps the same envs to the same observations, tests/envs/test_workers.py),
#: except overlap, whose policy lag a sweep turns off where it runs a run per core.
RESUME_KEYS = ("progress", "tensorboard", "torch_threads", "total_steps", "env.vectorization",
               "env.num_workers", "log_every_steps", "overlap")


def flatten(node: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """A nested config as dotted keys (``ppo.lr``), the way overrides name them."""
    out: dict[str, Any] = {}
    for k, v in node.items():
        out.update(flatten(v, f"{prefix}{k}.") if isinstance(v, dict) else {f"{prefix}{k}": v})
    return out


def resume_overrides(saved: dict[str, Any], overrides: list[str]) -> dict[str, Any]:
    """A saved config with the overrides a resume accepts; one line naming any other."""
    given = parse_overrides(overrides)
    refused = [k for k in flatten(given) if k not in RESUME_KEYS]
    if refused:
        raise ConfigError(
            f"--resume cannot change {', '.join(repr(k) for k in refused)}: it would change what the "
            f"run computes. A resume accepts {', '.join(RESUME_KEYS)}; for anything else start a new "
            "run (another name= or seed=)"
        )
    return deep_merge(saved, given)
