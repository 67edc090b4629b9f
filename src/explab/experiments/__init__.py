"""Presets, the demo, sweeps and the studies that reproduce the seed documents; importing this
registers the shipped studies (:func:`explab.experiments.study.studies`)."""

from explab.experiments import studies  # noqa: F401  (registers the shipped studies)
