"""What many tests do: train a run and look at it before it closes, and check that a run
stopped and resumed ends where the same run trained straight through ends.

Import it as ``from helpers import trained`` (the tests' conftest directory is on the path)."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch

from explab.config import Config
from explab.training import Trainer


def state_of(tr: Trainer) -> dict[str, torch.Tensor]:
    """A copy of the policy's weights, the state most resume tests compare."""
    return {k: v.detach().clone() for k, v in tr.policy.state_dict().items()}


def trained(cfg: Config, run_dir: str | Path | None = None, *, stop_at: int | None = None,
            resume: bool = False, then: Callable[[Trainer], Any] | None = None,
            before: Callable[[Trainer], None] | None = None) -> Any:
    """Train ``cfg`` in ``run_dir`` (its own, unset) to ``stop_at`` or its end, and return
    ``then(trainer)``, taken before the trainer closes (the trainer itself, closed, without
    ``then``). ``before(trainer)`` runs once it is built (or resumed), before it trains."""
    with Trainer(cfg, run_dir=run_dir, resume=resume) as tr:
        if before is not None:
            before(tr)
        tr.train(stop_at_step=stop_at)
        return tr if then is None else then(tr)


def assert_same(a: Any, b: Any, where: str = "") -> None:
    """``a`` and ``b`` equal bit for bit: nested mappings and sequences of tensors, arrays and
    plain values."""
    if isinstance(a, Mapping):
        assert isinstance(b, Mapping) and a.keys() == b.keys(), f"{where}: keys {list(a)} != {list(b)}"
        for k in a:
            assert_same(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, torch.Tensor):
        assert isinstance(b, torch.Tensor) and torch.equal(a, b), f"{where}: tensors differ"
    elif isinstance(a, np.ndarray):
        assert np.array_equal(a, b), f"{where}: arrays differ"
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), f"{where}: lengths {len(a)} != {len(b)}"
        for i, (x, y) in enumerate(zip(a, b)):
            assert_same(x, y, f"{where}[{i}]")
    else:
        assert a == b, f"{where}: {a!r} != {b!r}"


def assert_resume_matches(cfg: Config, tmp: Path, stop_at: int,
                          state: Callable[[Trainer], Any] = state_of,
                          on_resume: Callable[[Trainer], None] | None = None,
                          cfg_split: Config | None = None) -> tuple[Any, Any]:
    """The run trained straight through (in ``tmp/full``) against the same run stopped at
    ``stop_at`` and resumed (``tmp/split``): ``state`` of each at its end must be the same bit
    for bit. ``on_resume(trainer)`` checks the resumed trainer before it trains on;
    ``cfg_split`` is the config of the stopped run where it must differ (its own run_root).
    Returns both states, for the caller's own checks."""
    full = trained(cfg, tmp / "full", then=state)
    split = cfg if cfg_split is None else cfg_split
    trained(split, tmp / "split", stop_at=stop_at)
    resumed = trained(split, tmp / "split", resume=True, before=on_resume, then=state)
    assert_same(full, resumed, "full vs resumed")
    return full, resumed
