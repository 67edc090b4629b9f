"""Presets, sweeps and the studies that reproduce the seed documents; importing this registers
the shipped studies (:mod:`explab.experiments.studies`), so :func:`get_study` here finds them."""

from explab.experiments import studies  # noqa: F401  (registers the shipped studies)
from explab.study.model import get_study

__all__ = ["get_study"]
