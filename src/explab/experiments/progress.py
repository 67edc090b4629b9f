"""How far a run has got, read cheaply from its own log: what a sweep's progress line polls,
and what the archive and the reports compare copies of a run by."""

from __future__ import annotations

from pathlib import Path


def run_progress(run_dir: Path) -> int:
    """The last step a run has logged (its metrics.csv's last row), 0 before any: cheap
    enough to poll, as only the file's tail is read."""
    path = run_dir / "metrics.csv"
    try:
        with open(path, "rb") as fh:
            header = fh.readline().decode("utf-8", "replace").strip().split(",")
            fh.seek(0, 2)
            size = fh.tell()
            fh.seek(max(0, size - 4096))
            lines = fh.read().decode("utf-8", "replace").strip().splitlines()
        if not lines:
            return 0
        col = header.index("step")
        return int(float(lines[-1].split(",")[col]))
    except (OSError, ValueError, IndexError):
        return 0
