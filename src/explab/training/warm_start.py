"""Warm start (``init_from``): a new run begins from another run's weights.

Seed 001 pre-trains RND on MultiRoom-N4 and goes on to N6 "with the learned weights
retained". ``init_from`` names the first run (its directory or a checkpoint file); the new
run copies its learner's weights and its intrinsic model's weights (and observation
normaliser) and starts at step 0 with fresh optimisers, counters, RNG streams, replay and
environments. Which entries of a component's ``state_dict`` are weights, each component
declares (``warm_keys``); everything else comes from the new run's own fresh state, so the
loaded result is exactly "a fresh run with these weights". Shapes must match, or one
:class:`ExplabError` names both runs and the first tensor that differs.

What stays the new run's own: the trainer's intrinsic-return normaliser, and the method's
warm-up, which still runs (for RND its random-action observations of the new env merge into
the loaded observation normaliser; for EC it is the R-network's pre-training).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any, NoReturn

import numpy as np
import torch

from explab.envs.suite import get_suite
from explab.errors import CheckpointError, ExplabError
from explab.training.checkpoint import load_checkpoint


def source_checkpoint(source: str | Path) -> Path:
    """A run directory's ``checkpoints/latest.pt``, or the checkpoint file itself."""
    path = Path(source).expanduser()
    return path / "checkpoints" / "latest.pt" if path.is_dir() else path


def _mismatch(here: Any, there: Any, where: str) -> str | None:
    """The first place where ``there`` (the source's state) does not fit ``here``, or None."""
    if isinstance(here, (torch.Tensor, np.ndarray)):
        if type(there) is not type(here):
            return f"{where} is a {type(there).__name__} in the source, a {type(here).__name__} here"
        if tuple(here.shape) != tuple(there.shape) or here.dtype != there.dtype:
            return (f"{where} has shape {list(there.shape)} ({there.dtype}) in the source and "
                    f"{list(here.shape)} ({here.dtype}) here")
        return None
    if isinstance(here, dict):
        if not isinstance(there, dict):
            return f"{where} is a {type(there).__name__} in the source, a mapping here"
        missing = [k for k in here if k not in there]
        extra = [k for k in there if k not in here]
        if missing or extra:
            what = f"lacks {missing[0]!r}" if missing else f"has {extra[0]!r}, which this run's lacks"
            return f"{where} in the source {what}"
        for key, value in here.items():
            found = _mismatch(value, there[key], f"{where}[{key!r}]")
            if found:
                return found
    return None


def _copy_weights(component: Any, what: str, saved: dict[str, Any],
                  fail: Callable[[str], NoReturn]) -> tuple[str, ...]:
    """Load ``component.warm_keys`` of ``saved`` into ``component``; the rest of its state
    stays its own (fresh). Returns the keys copied."""
    keys = component.warm_keys
    if keys is None:
        raise ExplabError(
            f"init_from: the {what} {type(component).__name__} does not declare which of its state "
            "is weights (its class attribute warm_keys), so it cannot be warm-started. Declare "
            "warm_keys, or start without init_from"
        )
    own = component.state_dict()
    for key in keys:
        if key not in saved:
            fail(f"the source's {what} state has no {key!r}")
        found = _mismatch(own[key], saved[key], f"{what}.{key}")
        if found:
            fail(found)
    try:
        component.load_state_dict({**own, **{k: saved[k] for k in keys}})
    except (KeyError, RuntimeError, ValueError, TypeError) as err:
        fail(f"its {what} weights do not load ({err})")
    return tuple(keys)


def warm_start(cfg: Any, run_dir: Path, learner: Any, intrinsic: Any | None) -> str:
    """Copy the weights of ``cfg.init_from`` into ``learner`` (and ``intrinsic``); returns
    the line to keep in the run's log."""
    path = source_checkpoint(cfg.init_from)
    here = f"this run ('{run_dir}')"
    try:
        ck = load_checkpoint(path)
    except CheckpointError as err:
        raise CheckpointError(f"init_from='{cfg.init_from}' cannot warm-start {here}: {err}") from None
    source = f"'{path.resolve()}'"

    def fail(why: str) -> NoReturn:
        raise ExplabError(
            f"init_from: cannot warm-start {here} from {source}: {why}. A warm start needs the "
            "same observations and networks (env observation space, minigrid.obs/features, "
            "model.*, the intrinsic method's sizes) in both runs"
        )

    saved_cfg = ck.get("config") or {}
    if ck.get("algo") != cfg.algo or "learner" not in ck:
        fail(f"the source was trained with algo={ck.get('algo')}, this run uses algo={cfg.algo}")
    # What the suite puts between the env and the agent is part of what the weights were
    # trained on (minigrid's fixed thesis CNN): the same must feed them here.
    mismatch = get_suite(cfg).warm_start_mismatch(saved_cfg, cfg.to_dict())
    if mismatch is not None:
        fail(mismatch)
    parts = [f"learner {cfg.algo}: " + ", ".join(_copy_weights(learner, "learner", ck["learner"], fail))]
    method = cfg.intrinsic.method
    saved_method = (saved_cfg.get("intrinsic") or {}).get("method", "none")
    if intrinsic is not None:
        if ck.get("intrinsic") is None:
            parts.append(f"intrinsic {method}: fresh (the source has no intrinsic model)")
        elif saved_method != method:
            fail(f"the source's intrinsic model is intrinsic.method={saved_method}, this run's is {method}")
        else:
            parts.append(f"intrinsic {method}: "
                         + ", ".join(_copy_weights(intrinsic, "intrinsic", ck["intrinsic"], fail)))
    elif ck.get("intrinsic") is not None:
        parts.append(f"the source's intrinsic model ({saved_method}) is not used")
    return (f"warm start from {source} (its step {ck.get('global_step')}): " + "; ".join(parts)
            + "; optimisers, counters and envs fresh")
