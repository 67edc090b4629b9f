"""How far a run has got, read cheaply from its own log: what a sweep's progress line polls,
and what the archive and the reports compare copies of a run by."""

from __future__ import annotations

import re
from pathlib import Path

#: the step a line of a run's log.txt was written at (``Trainer.note``: "<date> <time> step N: ...")
_LOG_STEP = re.compile(r"^\S+ \S+ step (\d+): ")


def _tail(path: Path, size: int = 4096) -> tuple[str, list[str]]:
    """The file's first line and the lines of its last ``size`` bytes (only those are read)."""
    with open(path, "rb") as fh:
        first = fh.readline().decode("utf-8", "replace").strip()
        fh.seek(0, 2)
        end = fh.tell()
        fh.seek(max(0, end - size))
        return first, fh.read().decode("utf-8", "replace").strip().splitlines()


def run_progress(run_dir: Path) -> int:
    """The last step a run has logged (its metrics.csv's last row), 0 before any: cheap
    enough to poll, as only the file's tail is read."""
    try:
        header, lines = _tail(run_dir / "metrics.csv")
        if not lines:
            return 0
        col = header.split(",").index("step")
        return int(float(lines[-1].split(",")[col]))
    except (OSError, ValueError, IndexError):
        return 0


def live_progress(run_dir: Path) -> int:
    """:func:`run_progress`, or before a run's first metrics row the step of its log's last
    line: a counted warm-up (EC's R-network pre-training, minutes long) logs its progress
    there, and a sweep's progress line would otherwise read 0 until it ends."""
    logged = run_progress(run_dir)
    if logged:
        return logged
    try:
        _, lines = _tail(run_dir / "log.txt")
    except OSError:
        return 0
    match = _LOG_STEP.match(lines[-1]) if lines else None
    return int(match.group(1)) if match else 0
