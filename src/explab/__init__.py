"""explab: curiosity-driven exploration for sparse-reward, partially observable RL."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

if TYPE_CHECKING:
    from explab.training.loading import Agent


def load(path: Any, which: str = "latest") -> Agent:
    """A trained agent from a run directory or checkpoint: ``explab.load(run).predict(obs)``;
    ``which="best"``: the run's best evaluated policy (``checkpoints/best.pt``)."""
    from explab.training.loading import load as _load

    return _load(path, which)
