"""Seeding and RNG state capture, so a resumed run draws the same numbers as an unbroken one."""

from __future__ import annotations

import random
from typing import Any

import numpy as np
import torch


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def rng_state() -> dict[str, Any]:
    """The global generators' states: Python's (a tuple of ints), numpy's legacy MT19937 (a
    tuple holding a uint32 array) and torch's CPU (a uint8 tensor). All of it goes through
    ``save_checkpoint``/``load_checkpoint`` unchanged, so the caller stores it as is."""
    return {
        "python": random.getstate(),
        "numpy": np.random.get_state(legacy=True),
        "torch": torch.get_rng_state(),
    }


def set_rng_state(state: dict[str, Any]) -> None:
    """Restore what :func:`rng_state` returned, after which every generator draws the same
    numbers as it would have at the moment of capture."""
    random.setstate(state["python"])
    np.random.set_state(state["numpy"])
    torch.set_rng_state(state["torch"])
