"""Typed run configuration, the ground floor every component stands on.

Configs are nested dataclasses so that every key has a type and a default. They are built from
a preset, an optional YAML file and ``key=value`` overrides; every unknown key, wrong type or
unknown choice raises one :class:`~explab.errors.ConfigError` that names the key and what it
accepts. The rooms:

* :mod:`~explab.config.checks` — the shared range checks (a leaf: components import it);
* :mod:`~explab.config.parse` — values from text and YAML, merging, what a resume may change;
* :mod:`~explab.config.schema` — the tree of dataclasses and the registered sections on it;
* :mod:`~explab.config.keydocs` — every key's type, default and meaning;
* :mod:`~explab.config.assemble` — :func:`build_config` and :func:`validate`, the one step
  that loads the components, builds the config and resolves its defaults.
"""

from explab.config.assemble import build_config, validate
from explab.config.checks import Number, check_device, check_positive, check_range, check_unit
from explab.config.keydocs import KeyDoc, describe_keys, field_comments, key_docs
from explab.config.parse import (
    RESUME_KEYS,
    deep_merge,
    flatten,
    load_yaml,
    parse_overrides,
    resume_overrides,
)
from explab.config.schema import (
    Config,
    EnvConfig,
    EvalConfig,
    IntrinsicConfig,
    ModelConfig,
    config_yaml,
    save_config,
)

__all__ = [
    "RESUME_KEYS", "Config", "EnvConfig", "EvalConfig", "IntrinsicConfig", "KeyDoc", "ModelConfig",
    "Number", "build_config", "check_device", "check_positive", "check_range", "check_unit",
    "config_yaml", "deep_merge", "describe_keys", "field_comments", "flatten", "key_docs",
    "load_yaml", "parse_overrides", "resume_overrides", "save_config", "validate",
]
