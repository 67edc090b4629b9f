"""The optimisers every learner uses, so that their speed settings live in one place."""

from __future__ import annotations

from collections.abc import Iterable

import torch

# torch's fused CPU Adam does the whole update in one kernel per parameter group instead of a
# dozen foreach ops: 15-25 % off a small MLP's minibatch step (benchmarks/speed/levers.py), the same
# arithmetic (tests/training/test_fast_paths.py). A module attribute so that the test can turn it off.
FUSED = True


def adam(params: Iterable[torch.nn.Parameter], lr: float, eps: float = 1e-8) -> torch.optim.Adam:
    return torch.optim.Adam(params, lr=lr, eps=eps, fused=FUSED or None)


def rmsprop(params: Iterable[torch.nn.Parameter], lr: float, alpha: float = 0.99,
            eps: float = 1e-8) -> torch.optim.RMSprop:
    """torch's RMSprop (no momentum, torch's defaults), its foreach kernels asked for
    explicitly: torch has no fused CPU RMSprop. Seed 002's Table 1 trains every network
    with RMSprop."""
    return torch.optim.RMSprop(params, lr=lr, alpha=alpha, eps=eps, foreach=True)


def make_optimizer(kind: str, params: Iterable[torch.nn.Parameter], lr: float,
                   eps: float = 1e-5) -> torch.optim.Optimizer:
    """``kind`` is a config's ``optimizer`` key: ``adam`` or ``rmsprop``."""
    return adam(params, lr=lr, eps=eps) if kind == "adam" else rmsprop(params, lr=lr, eps=eps)
