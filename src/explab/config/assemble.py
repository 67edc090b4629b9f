"""The one assembly step: load the components, build the config from a preset, a file and
overrides, then validate it, which resolves every default that depends on other keys once,
in the components' own ``check(cfg)`` (never again when a component is built).

The components are reached through the registries (:mod:`explab.registry`), which import
them by name; nothing here imports a component.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from explab.config.checks import check_device
from explab.config.parse import coerce, deep_merge, load_yaml, parse_overrides
from explab.config.schema import Config
from explab.errors import ConfigError
from explab.registry import LEARNERS, METHODS, SUITES


def validate(cfg: Config) -> Config:
    """Checks across keys that the types alone cannot express. The common ones are here; the
    suite, the learner and the intrinsic method check their own sections (each section
    dataclass may define ``check(cfg)``), and fill in the defaults that depend on others."""
    cfg.check()
    cfg.env.check(cfg)
    cfg.eval.check(cfg)
    check_device(cfg.device)
    suite = SUITES.get_or_raise(cfg.suite)
    learner = LEARNERS.get_or_raise(cfg.algo)
    method = None if cfg.intrinsic.method == "none" else METHODS.get_or_raise(cfg.intrinsic.method)
    if cfg.normalize_reward and not getattr(learner, "actor_critic", False):
        raise ConfigError(
            f"config key 'normalize_reward' is for on-policy learners (ppo, a2c); algo={cfg.algo} "
            "learns from replayed rewards. Set normalize_reward=false"
        )
    if cfg.overlap and not getattr(learner, "actor_critic", False):
        raise ConfigError(
            f"config key 'overlap' is for on-policy actor-critic learners (ppo, a2c); algo={cfg.algo} "
            "has no rollout to collect while it learns. Set overlap=false"
        )
    # the suite says which of its settings keeps its envs out of worker processes
    blocker = suite().overlap_unsupported(cfg) if cfg.overlap else None
    if cfg.overlap and (cfg.env.vectorization != "worker" or blocker is not None):
        raise ConfigError(
            "config key 'overlap' needs every env in a worker process, which the collector and the "
            "learner both reach: set env.vectorization=worker, or overlap=false (got "
            + (f"{blocker})" if cfg.env.vectorization == "worker"
               else f"env.vectorization={cfg.env.vectorization})")
        )
    ic = cfg.intrinsic
    if ic.ext_coef is None:
        ic.ext_coef = 1.0 if method is None else 2.0
    if ic.int_coef is None:
        ic.int_coef = 0.0 if method is None else 1.0
    for component, section in ((suite, cfg.suite), (learner, cfg.algo)):
        if getattr(component, "config_class", None) is not None:
            _check_section(getattr(cfg, section), cfg)
    cfg.model.check(cfg)
    suite().check(cfg)
    if ic.warmup_steps is None:
        ic.warmup_steps = 50 * int(getattr(getattr(cfg, cfg.algo, None), "num_steps", 128))
    ic.check(cfg)
    if method is not None and getattr(method, "config_class", None) is not None:
        _check_section(getattr(ic, ic.method), cfg)
    return cfg


def _check_section(section: Any, cfg: Config) -> None:
    check = getattr(section, "check", None)
    if check is not None:
        check(cfg)



def build_config(
    preset: dict[str, Any] | None = None,
    file: str | Path | None = None,
    overrides: list[str] | None = None,
    imports: list[str] | None = None,
) -> Config:
    """Preset, then YAML file, then overrides; each later source wins. ``imports`` (the
    CLI's ``--import``) add to the ``imports`` these name."""
    data: dict[str, Any] = dict(preset or {})
    if file is not None:
        data = deep_merge(data, load_yaml(file))
    if overrides:
        data = deep_merge(data, parse_overrides(overrides))
    if imports:
        named = coerce(list[str], data.get("imports") or [], "imports")
        data["imports"] = [*named, *imports]
    return validate(Config.from_dict(data))
