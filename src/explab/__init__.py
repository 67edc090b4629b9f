"""explab: curiosity-driven exploration for sparse-reward, partially observable RL."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

if TYPE_CHECKING:
    import gymnasium as gym

    from explab.config import Config
    from explab.training.loading import Agent


def load(path: Any, which: str = "latest") -> Agent:
    """A trained agent from a run directory or checkpoint: ``explab.load(run).predict(obs)``;
    ``which="best"``: the run's best evaluated policy (``checkpoints/best.pt``)."""
    from explab.training.loading import load as _load

    return _load(path, which)


def load_config(source: Any) -> Config:
    """The resolved config of a run directory, checkpoint ``.pt``, config ``.yaml``, preset
    name, loaded agent or :class:`~explab.config.Config`: what a run computes with."""
    from pathlib import Path

    from explab.config import Config, build_config, validate
    from explab.errors import ConfigError

    if isinstance(source, Config):
        return source
    if isinstance(getattr(source, "cfg", None), Config):  # an explab.load(...) agent
        return source.cfg
    path = Path(source)
    if path.is_dir():
        if not (path / "config.yaml").is_file():
            raise ConfigError(f"'{path}' is not a run directory (no config.yaml). Pass the directory "
                              "`explab train` printed")
        path = path / "config.yaml"
    if path.suffix == ".pt":
        from explab.training.checkpoint import load_checkpoint

        return validate(Config.from_dict(load_checkpoint(path)["config"]))
    if path.suffix in (".yaml", ".yml"):
        return build_config(file=path)
    from explab.experiments.presets import get_preset

    return build_config(get_preset(str(source)))


def make_env(source: Any, render_mode: str | None = None) -> gym.Env:
    """One env as a run steps it: its suite's wrappers, observation view, layout seed and
    episode limit, so that ``explab.load(run).predict`` takes its observations. ``source`` is
    what :func:`load_config` takes (a run directory, usually)."""
    from explab.envs import get_suite

    cfg = load_config(source)
    return get_suite(cfg).make_env(cfg, render_mode=render_mode)
