"""Checkpoints: written atomically, kept as a short history, read back safely.

Safe: files are read with ``torch.load(weights_only=True)``, which builds only tensors and
plain Python values, so a crafted file cannot run code. numpy arrays and scalars, which
``weights_only`` refuses, are stored tagged (dtype, shape, raw bytes in a uint8 tensor) and
rebuilt on load, so a payload round-trips bit for bit with its dtypes; the trainer passes
arrays as they are.

History: each save writes ``step_<global_step:012d>.pt`` beside ``latest.pt`` and a copy of
it as ``latest.pt``, each atomically, keeping the newest ``keep`` step files. The two are
separate files (never hard links), so that damage to one leaves the other: if ``latest.pt``
is missing or unreadable, loading falls back to the newest step file that reads, and says so
in one line.

Capture and restore: :func:`capture` is what goes into a trainer's checkpoint, everything its
run needs to go on exactly where it stopped; :func:`restore` puts it back.

Best: ``best.pt`` (:func:`write_checkpoint`, outside the history) holds the payload of the
evaluation that scored best so far; the trainer's evaluation writes it
(:func:`~explab.training.evaluation.evaluate_run`) and ``explab.load(which="best")``,
``explab eval --checkpoint best`` read it.
"""

from __future__ import annotations

import os
import pickle
import re
import shutil
import sys
from collections import OrderedDict
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch
import yaml

from explab.config import load_yaml
from explab.core.atomic import atomic_write, atomic_write_text
from explab.core.safe_pickle import safe_loads
from explab.core.seeding import rng_state, set_rng_state
from explab.errors import CheckpointError, ExplabError

if TYPE_CHECKING:
    from explab.training.trainer import Trainer

#: 2: arrays stored tagged and read with weights_only (1 held pickled numpy objects).
FORMAT_VERSION = 2
LATEST_NAME = "latest.pt"
#: an archived run's one checkpoint (``explab sweep --archive``), beside its config and logs
ARCHIVED_NAME = "checkpoint.pt"
BEST_NAME = "best.pt"
_STEP_RE = re.compile(r"^step_(\d{12,})\.pt$")

_ARRAY_TAG = "__explab_ndarray__"
_INT_TAG = "__explab_bigint__"
_TAGS = (_ARRAY_TAG, _INT_TAG)
# Pickle protocol 2 writes ints in LONG1 (up to 255 bytes), the only long opcode weights_only
# reads; larger ints (never in explab's own state, but cheap to allow) go as hex text.
_MAX_PLAIN_INT_BITS = 2000
_LEAVES = (type(None), bool, int, float, complex, str, bytes, bytearray, torch.dtype, torch.device, torch.Size)


# ----------------------------------------------------------------------------- encoding
def _encode_array(arr: np.ndarray, where: str) -> tuple[Any, ...]:
    dtype = arr.dtype
    if dtype.hasobject:
        raise CheckpointError(f"cannot checkpoint {where}: a numpy array of Python objects ({dtype})")
    spec: Any = dtype.str if dtype.fields is None and dtype.subdtype is None else dtype.descr
    if np.dtype(spec) != dtype:
        raise CheckpointError(f"cannot checkpoint {where}: numpy dtype {dtype!r} does not round-trip")
    order = "F" if arr.flags.f_contiguous and not arr.flags.c_contiguous else "C"
    data = torch.from_numpy(np.frombuffer(bytearray(arr.tobytes(order=order)), dtype=np.uint8))
    return (spec, list(arr.shape), data, order)


def _encode(obj: Any, where: str) -> Any:
    """``obj`` with numpy values (and huge ints) tagged; containers are copied only where
    something inside changed, so a state_dict keeps its ``_metadata``."""
    if isinstance(obj, np.ndarray):
        return {_ARRAY_TAG: (*_encode_array(obj, where), False)}
    if isinstance(obj, np.generic):
        return {_ARRAY_TAG: (*_encode_array(np.asarray(obj), where), True)}
    if isinstance(obj, torch.Tensor):
        return obj
    kind = type(obj)
    if kind is int and obj.bit_length() > _MAX_PLAIN_INT_BITS:
        return {_INT_TAG: hex(obj)}
    if kind in _LEAVES:
        return obj
    if kind in (dict, OrderedDict):
        items, changed = [], False
        for key, value in obj.items():
            if type(key) not in _LEAVES and type(key) is not tuple:
                raise CheckpointError(f"cannot checkpoint {where}: a dict key of type {type(key).__name__}")
            if key in _TAGS:
                raise CheckpointError(f"cannot checkpoint {where}: the key {key!r} is reserved for explab")
            new = _encode(value, f"{where}[{key!r}]")
            changed |= new is not value
            items.append((key, new))
        return _rebuilt(obj, items) if changed else obj
    if kind in (list, tuple):
        new_items = [_encode(v, f"{where}[{i}]") for i, v in enumerate(obj)]
        if all(n is o for n, o in zip(new_items, obj)):
            return obj
        return new_items if kind is list else tuple(new_items)
    if kind is set:
        if not all(type(v) in _LEAVES for v in obj):
            raise CheckpointError(f"cannot checkpoint {where}: a set may hold only plain values")
        return obj
    raise CheckpointError(
        f"cannot checkpoint {where}: a {kind.__module__}.{kind.__qualname__} is not a tensor, "
        "numpy value or plain Python value (dict, list, tuple, set, str, bytes, number, None)"
    )


def _rebuilt(obj: dict, items: list[tuple[Any, Any]]) -> dict:
    new = type(obj)(items)
    if type(obj) is OrderedDict:
        new.__dict__.update(obj.__dict__)  # a module state_dict's _metadata (versions)
    return new


def _decode_array(fields: Any, path: Path) -> Any:
    try:
        spec, shape, data, order, scalar = fields
        dtype = np.dtype(spec if isinstance(spec, str) else [tuple(f) for f in spec])
        if dtype.hasobject or not isinstance(data, torch.Tensor) or data.dtype != torch.uint8 or order not in ("C", "F"):
            raise ValueError("malformed")
        arr = np.frombuffer(data.numpy(), dtype=dtype).reshape(tuple(shape), order=order).copy(order=order)
    except (TypeError, ValueError) as err:
        raise CheckpointError(f"checkpoint '{path}' holds a damaged numpy array ({err})") from None
    return arr[()] if scalar else arr


def _decode(obj: Any, path: Path) -> Any:
    kind = type(obj)
    if kind is dict and len(obj) == 1:
        ((key, value),) = obj.items()
        if key == _ARRAY_TAG:
            return _decode_array(value, path)
        if key == _INT_TAG:
            try:
                return int(value, 16)
            except (TypeError, ValueError):
                raise CheckpointError(f"checkpoint '{path}' holds a damaged integer") from None
    if kind in (dict, OrderedDict):
        items, changed = [], False
        for key, value in obj.items():
            new = _decode(value, path)
            changed |= new is not value
            items.append((key, new))
        return _rebuilt(obj, items) if changed else obj
    if kind in (list, tuple):
        new_items = [_decode(v, path) for v in obj]
        if all(n is o for n, o in zip(new_items, obj)):
            return obj
        return new_items if kind is list else tuple(new_items)
    return obj


# ----------------------------------------------------------------------------- files
def step_path(directory: str | Path, global_step: int) -> Path:
    """Where the history copy of the checkpoint at ``global_step`` lives."""
    return Path(directory) / f"step_{int(global_step):012d}.pt"


def step_files(directory: str | Path) -> list[tuple[int, Path]]:
    """The history files in ``directory``, oldest step first."""
    directory = Path(directory)
    if not directory.is_dir():
        return []
    found = []
    for entry in directory.iterdir():
        match = _STEP_RE.match(entry.name)
        if match and entry.is_file():
            found.append((int(match.group(1)), entry))
    return sorted(found)


def write_checkpoint(path: str | Path, payload: dict[str, Any]) -> None:
    """Write ``payload`` to ``path`` alone, atomically, in the format :func:`load_checkpoint`
    reads: for a file outside the step history, such as ``best.pt``."""
    encoded = {"format_version": FORMAT_VERSION, **_encode(payload, "payload")}
    atomic_write(Path(path), lambda tmp: torch.save(encoded, tmp))


def save_checkpoint(path: str | Path, payload: dict[str, Any], keep: int = 3) -> None:
    """Write ``payload`` as ``step_<global_step>.pt`` beside ``path``, copy it to ``path`` (the
    trainer's ``checkpoints/latest.pt``; a copy, not a link, so that a fault in one file is
    not in the other), and delete all but the newest ``keep`` step
    files. Step files past this step are deleted too: they belong to a run that was resumed
    from before them, so they are not its history (and were unreadable, or it would not have
    gone back). ``keep=0`` keeps only ``path``."""
    path = Path(path)
    if keep < 0:
        raise ValueError(f"keep must be >= 0, got {keep}")
    try:
        step = int(payload["global_step"])
    except (KeyError, TypeError, ValueError):
        raise CheckpointError("a checkpoint payload needs an integer 'global_step'") from None
    target = step_path(path.parent, step)
    write_checkpoint(target, payload)
    if target != path:
        atomic_write(path, lambda tmp: shutil.copyfile(target, tmp))
    older = [p for s, p in step_files(path.parent) if s <= step]
    stale = [p for s, p in step_files(path.parent) if s > step]
    for old in [*stale, *older[: max(len(older) - keep, 0)]]:
        if old != path:
            old.unlink(missing_ok=True)


class _Unreadable(Exception):
    """A checkpoint that cannot be read: ``reason`` follows "is" ("corrupt or truncated (...)")."""

    def __init__(self, path: Path, reason: str) -> None:
        self.message = f"checkpoint '{path}' is {reason}"
        super().__init__(self.message)
        self.reason = reason


def _weights_only_reason(err: Exception) -> str:
    """The line of torch's weights_only refusal that names what was refused."""
    lines = [ln.strip() for ln in str(err).splitlines() if ln.strip()]
    for line in lines:
        if any(w in line for w in ("GLOBAL", "Unsupported", "unsupported", "Can only", "Only persistent")):
            return line.removeprefix("WeightsUnpickler error: ")
    return lines[-1] if lines else type(err).__name__


def _damage(err: Exception) -> str:
    """Torch's complaint about a damaged file, its first sentence only (the rest is advice
    that explab's own line gives)."""
    text = next((ln.strip() for ln in str(err).splitlines() if ln.strip()), "")
    return f"corrupt or truncated ({type(err).__name__}: {text.split('. ', 1)[0].rstrip('.')})"


def _read(path: Path) -> dict[str, Any]:
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as err:
        if "Weights only load failed" not in str(err):
            raise _Unreadable(path, _damage(err)) from None
        raise _Unreadable(
            path, "not a safe explab checkpoint: it asks to build objects that "
            f"explab never saves ({_weights_only_reason(err)}). It was refused and nothing in it "
            "ran. It may be damaged, crafted to run code, or written before explab checkpoint "
            f"format {FORMAT_VERSION}; load only checkpoints written by this explab"
        ) from None
    except Exception as err:  # noqa: BLE001  (torch raises many types for a damaged file)
        raise _Unreadable(path, _damage(err)) from None
    if not isinstance(payload, dict) or payload.get("format_version") != FORMAT_VERSION:
        raise CheckpointError(f"checkpoint '{path}' is not an explab checkpoint of format {FORMAT_VERSION}")
    return _decode(payload, path)


def tell(text: str) -> None:
    """explab's own line on stderr, for a caller without a run log (eval, render, load)."""
    print(f"explab: {text}", file=sys.stderr)


def load_checkpoint(path: str | Path, note: Callable[[str], None] = tell) -> dict[str, Any]:
    """Read the checkpoint at ``path``. For a ``latest.pt`` that is missing or unreadable
    (corrupt, or refused as unsafe), read the newest step file beside it that reads and say
    so in one line through ``note`` (the trainer's log; else stderr): which file was used
    instead, at which step, and why. Raise one CheckpointError if none reads."""
    path = Path(path)
    candidates = [path]
    linked: list[Path] = []  # step files that are latest.pt itself (earlier explab hard-linked them)
    if path.name == LATEST_NAME:
        for _, step_file in reversed(step_files(path.parent)):
            (linked if _same_file(step_file, path) else candidates).append(step_file)
    bad: list[_Unreadable] = []
    for candidate in candidates:
        if not candidate.is_file():
            bad.append(_Unreadable(candidate, "missing"))
            continue
        try:
            payload = _read(candidate)
        except _Unreadable as err:
            bad.append(err)
            continue
        if bad:
            note(f"{'; '.join(err.message for err in bad)}: loaded '{candidate}' (step "
                 f"{payload.get('global_step', '?')}) instead")
        return payload
    if bad[0].reason == "missing" and len(bad) == 1:
        raise CheckpointError(f"no checkpoint at '{path}'. Train first, or pass a run directory that has checkpoints/latest.pt")
    others = f" The {len(bad) - 1} step checkpoint(s) beside it are unreadable too." if len(bad) > 1 else ""
    if linked:
        others += (f" {', '.join(repr(p.name) for p in linked)} is the same file (a hard link, as earlier explab "
                   "versions wrote them), so it is damaged too.")
    raise CheckpointError(f"{bad[0].message}.{others} Delete it and resume from an earlier copy, or start the run again")


def _same_file(a: Path, b: Path) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:  # one of them is missing
        return False


# ------------------------------------------------------------------- a trainer's state
def capture(tr: Trainer) -> dict[str, Any]:
    """Everything ``tr``'s run needs to go on exactly from this moment: weights, optimisers,
    normalisers, RNGs, the envs' own state where the suite can save it, the recurrent state,
    the episode counters and the exploration maps."""
    snapshot = tr.suite.snapshot(tr.cfg)
    return {
        "global_step": tr.global_step,
        "update_idx": tr.update_idx,
        "eval_round": tr.eval_round,
        "warmed_up": tr.warmed_up,
        "algo": tr.cfg.algo,
        "learner": tr.learner.state_dict(),
        "intrinsic": tr.intrinsic.state_dict() if tr.intrinsic is not None else None,
        "int_norm": tr.int_norm.state_dict(),
        "ext_norm": tr.ext_norm.state_dict() if tr.ext_norm is not None else None,
        "rng": rng_state(),
        "env_states": list(tr.envs.get_attr("state")) if snapshot else None,
        "obs": tr.obs.clone(),
        "starts": tr.starts.clone(),
        "state": tr.state,
        "episodes": tr.episodes.state_dict(),
        "visits": tr.visits.state_dict() if tr.visits is not None else None,
        "last_eval": dict(tr.last_eval),
        "success_seen": tr.success_seen,
        "best": tr.best,
        "actor_rng": None if tr.actor is tr.learner else tr.actor.policy.actor.generator.get_state(),
        "config": tr.cfg.to_dict(),
    }


def restore(tr: Trainer, ck: dict[str, Any]) -> None:
    """Put ``ck`` (a :func:`capture`) back into ``tr``, built from the same config. Envs
    that cannot be saved go on from fresh episodes, with a note."""
    if ck.get("algo", "ppo") != tr.cfg.algo:
        raise ExplabError(f"the checkpoint was trained with algo={ck.get('algo')}; the config asks for {tr.cfg.algo}")
    tr.global_step = ck["global_step"]
    tr.update_idx = ck["update_idx"]
    tr.eval_round = ck["eval_round"]
    tr.warmed_up = ck["warmed_up"]
    tr.learner.load_state_dict(ck["learner"])
    if tr.intrinsic is not None:
        if ck["intrinsic"] is None:
            raise ExplabError("the checkpoint was trained without an intrinsic method; the config asks for one")
        tr.intrinsic.load_state_dict(ck["intrinsic"])
    tr.int_norm.load_state_dict(ck["int_norm"])
    if tr.ext_norm is not None:
        if ck.get("ext_norm") is None:
            raise ExplabError("the checkpoint was trained without normalize_reward; the config asks for it")
        tr.ext_norm.load_state_dict(ck["ext_norm"])
    set_rng_state(ck["rng"])
    states = ck["env_states"]
    if states is None or all(state is None for state in states):
        # Envs that cannot be saved (envpool, ViZDoom, MuJoCo): go on from the fresh
        # reset, as new episodes; the run continues, but not bit for bit as an unbroken
        # one would.
        tr.episodes.reset()
        tr.note(f"resumed at step {tr.global_step} from fresh episodes: {tr.cfg.env.id}'s "
                "environments cannot be saved, so their episodes restart")
    else:
        for blob in states:  # refused here, as one clear error, before any worker sees it
            safe_loads(blob, tr.suite.state_modules)
        tr.envs.set_attr("state", states)
        tr.obs, tr.starts, tr.state = ck["obs"], ck["starts"], ck["state"]
        tr.episodes.load_state_dict(ck["episodes"])
    if tr.visits is not None and ck["visits"] is not None:
        tr.visits.load_state_dict(ck["visits"])
    tr.last_eval = ck["last_eval"]
    # a checkpoint from before the flag: an evaluation with a success column had seen it
    tr.success_seen = bool(ck.get("success_seen", "eval/success" in tr.last_eval))
    tr.best = ck.get("best")
    if tr.actor is not tr.learner and ck.get("actor_rng") is not None:
        tr.actor.policy.actor.generator.set_state(ck["actor_rng"])


def record_resumed_budget(tr: Trainer) -> None:
    """A resume that has nothing left to train says so; one that trains to another
    total_steps records it in config.yaml (the run's budget from now on; the other keys a
    resume may change say how this process runs it, not what the run is)."""
    total = tr.cfg.total_steps
    if tr.update_idx >= tr.num_updates:
        if tr.final_step < tr.global_step:  # not a total the run rounded up to
            tr.note(f"total_steps={total:,} is below the {tr.global_step:,} steps this run has "
                    "trained: nothing to train, and the run is kept as it is. To extend it, pass a "
                    f"total_steps above {tr.global_step:,}")
        else:
            tr.note(f"the run has trained its {tr.global_step:,} steps (total_steps={total:,}): "
                    "nothing to train. To extend it, resume with a larger total_steps=")
        return
    path = tr.run_dir / "config.yaml"
    saved = load_yaml(path) if path.is_file() else None
    if saved is not None and saved.get("total_steps") != total:
        atomic_write_text(path, yaml.safe_dump({**saved, "total_steps": total}, sort_keys=False))
        tr.note(f"config.yaml now says total_steps={total:,} (it said {saved.get('total_steps')})")
