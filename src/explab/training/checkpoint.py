"""Checkpoints: written atomically, read back with one clear error if damaged."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch

from explab.core.atomic import atomic_write
from explab.errors import CheckpointError

FORMAT_VERSION = 1


def save_checkpoint(path: str | Path, payload: dict[str, Any]) -> None:
    payload = {"format_version": FORMAT_VERSION, **payload}
    atomic_write(path, lambda tmp: torch.save(payload, tmp))


def load_checkpoint(path: str | Path) -> dict[str, Any]:
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"no checkpoint at '{path}'. Train first, or pass a run directory that has checkpoints/latest.pt")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as err:  # noqa: BLE001  (torch raises many types for a damaged file)
        raise CheckpointError(
            f"checkpoint '{path}' is corrupt or truncated ({type(err).__name__}: {err}). "
            "Delete it and resume from an earlier copy, or start the run again"
        ) from None
    if not isinstance(payload, dict) or payload.get("format_version") != FORMAT_VERSION:
        raise CheckpointError(
            f"checkpoint '{path}' is not an explab checkpoint of format {FORMAT_VERSION}"
        )
    return payload
