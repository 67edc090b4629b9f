"""Presets, the demo, and (later) sweeps and reports that reproduce the seed documents."""
