"""One process per run directory: a second process that would write into a run being trained
is refused with one line naming the holder.

The lock is ``fcntl.flock`` on ``<run>/run.lock``, which the kernel drops when its holder dies,
however it dies, so a killed run leaves no stale lock (a forked child shares it until it exits
too). The file says who holds it (pid, host, since when) for the message; it is never removed,
since a process that opened the old file and one that made a new one would both "hold" it.
Within a process the lock is re-entrant: a sweep's cell and its Trainer take the same one.
"""

from __future__ import annotations

import contextlib
import os
import socket
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Self

from explab.errors import ExplabError

LOCK_NAME = "run.lock"

try:
    import fcntl
except ImportError:  # pragma: no cover - not POSIX: runs are not locked
    fcntl = None  # type: ignore[assignment]


@dataclass
class _Held:
    fd: int
    count: int
    pid: int  # a forked child inherits the table, not the right to re-enter


_held: dict[str, _Held] = {}


def _same_file(fd: int, path: Path) -> bool:
    try:
        a, b = os.fstat(fd), os.stat(path)
    except OSError:
        return False
    return (a.st_dev, a.st_ino) == (b.st_dev, b.st_ino)


def holder(run_dir: str | Path) -> str:
    """Who holds (or last held) the run's lock, as the lock file says."""
    try:
        text = (Path(run_dir) / LOCK_NAME).read_text().strip()
    except OSError:
        text = ""
    return text or "another process"


def _refusal(run_dir: Path) -> ExplabError:
    who = holder(run_dir)
    pid = who.split()[1] if who.startswith("pid ") else "PID"
    return ExplabError(f"run directory '{run_dir}' is in use by {who}; wait for it to end, or stop "
                       f"it (`kill -TERM {pid}` saves a checkpoint) and run this again")


class RunLock:
    """``RunLock(run_dir).acquire()`` ... ``release()``, or a ``with`` block."""

    def __init__(self, run_dir: str | Path) -> None:
        self.run_dir = Path(run_dir)
        self.path = self.run_dir / LOCK_NAME
        self._key: str | None = None

    def acquire(self) -> Self:
        if self._key is not None or fcntl is None:
            return self
        self.run_dir.mkdir(parents=True, exist_ok=True)
        key = str(self.path.resolve())
        held = _held.get(key)
        if held is not None and held.pid == os.getpid() and _same_file(held.fd, self.path):
            held.count += 1
            self._key = key
            return self
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise _refusal(self.run_dir) from None
        except OSError:  # a file system without flock: train unlocked rather than not at all
            os.close(fd)
            return self
        info = f"pid {os.getpid()} on {socket.gethostname()} since {time.strftime('%Y-%m-%d %H:%M:%S')}\n"
        os.ftruncate(fd, 0)
        os.pwrite(fd, info.encode(), 0)
        count = 1
        if held is not None and held.pid == os.getpid():  # the directory was replaced under us
            count += held.count
            os.close(held.fd)
        _held[key] = _Held(fd, count, os.getpid())
        self._key = key
        return self

    def release(self) -> None:
        key, self._key = self._key, None
        held = _held.get(key) if key is not None else None
        if held is None or held.pid != os.getpid():
            return
        held.count -= 1
        if held.count <= 0:
            del _held[key]
            fcntl.flock(held.fd, fcntl.LOCK_UN)  # for forked children sharing it too
            os.close(held.fd)

    def __enter__(self) -> Self:
        return self.acquire()

    def __exit__(self, *exc: object) -> None:
        self.release()

    def __del__(self) -> None:  # a Trainer that failed half-built still lets go
        with contextlib.suppress(Exception):  # at interpreter exit the modules may be gone
            self.release()


def refuse_if_locked(run_dir: str | Path) -> None:
    """Raise the one-line refusal if another process holds ``run_dir``; before touching it
    (a sweep clears a run that never reached its first checkpoint)."""
    if (Path(run_dir) / LOCK_NAME).is_file():
        RunLock(run_dir).acquire().release()
