"""Stopping on a signal, and child processes that never outlive their parent.

Schedulers stop a job with SIGTERM (Slurm, systemd, ``timeout``) or SIGHUP (a closing
terminal), not with Ctrl-C, so the three mean one thing here: finish the update, save a
checkpoint, stop every child, exit with one line (:class:`GracefulStop`, the trainer's loop).

Several of them reach a whole process group at once (Ctrl-C, ``timeout``, systemd's
``KillMode=control-group``, a terminal's SIGHUP). A child that died of one would take the
update down with it before its checkpoint, so children start :func:`shielded`: they inherit a
blocked mask (a ViZDoom engine keeps it across its exec), and only the parent, which gets the
signal, stops them, in order. The other way round, a child must not outlive a parent killed
outright (``kill -9``, the OOM killer): :func:`die_with_parent` asks Linux for a signal when the
parent dies (``PR_SET_PDEATHSIG``), and :func:`orphaned` is the poll where no signal can come.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import sys
import threading
from collections.abc import Callable, Iterator
from types import FrameType
from typing import Any, Self

#: Ctrl-C, a scheduler's stop and a closing terminal: each means "save and stop"
STOP_SIGNALS: tuple[int, ...] = tuple(
    int(getattr(signal, name)) for name in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, name))

#: seconds between a child's checks that its parent is alive, where no signal tells it
PARENT_POLL_S = 1.0

_PR_SET_PDEATHSIG = 1  # <linux/prctl.h>

#: more reasons to stop than a signal (a pool worker's shared stop event, its parent's death)
_conditions: list[Callable[[], bool]] = []
#: the signals :class:`GracefulStop` takes in this process (a pool worker leaves SIGTERM alone)
_handled: tuple[int, ...] = STOP_SIGNALS
#: the last stop signal this process received, for its exit status
_last_signal: int | None = None


def signal_name(signum: int | None) -> str:
    if signum is None:
        return "a stop request"
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


class Stopped(KeyboardInterrupt):
    """A stop by ``signum`` (None: a stop condition), raised where Ctrl-C's KeyboardInterrupt
    is, so every ``except KeyboardInterrupt`` that saves and reports handles it too; ``saved``:
    a checkpoint was written first."""

    def __init__(self, signum: int | None = None, saved: bool = False) -> None:
        super().__init__()  # no text, as Ctrl-C's: callers say what stopped
        self.signum = signum
        self.saved = saved


def _signum(err: BaseException | None) -> int:
    return int(getattr(err, "signum", None) or _last_signal or signal.SIGINT)


def exit_code(err: BaseException | None = None) -> int:
    """128 + the stopping signal's number, as a shell reports a process that signal ended
    (130 for Ctrl-C, 143 for SIGTERM, 129 for SIGHUP)."""
    return 128 + _signum(err)


def stop_reason(err: BaseException | None = None) -> str:
    """``interrupted`` (Ctrl-C) or ``stopped by SIGTERM``, for the one line a command ends with."""
    signum = _signum(err)
    return "interrupted" if signum == signal.SIGINT else f"stopped by {signal_name(signum)}"


def add_stop_condition(condition: Callable[[], bool]) -> None:
    """Also stop (as a first signal would) once ``condition()`` is true; checked at the
    points where a loop may stop, so it should be cheap."""
    _conditions.append(condition)


def _in_main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


class GracefulStop:
    """While installed, the first stop signal only sets :attr:`requested`, for the loop to stop
    where it can save; a second raises :class:`Stopped` at once, without saving. Handlers go in
    the main thread only (Python's rule); elsewhere only the stop conditions count."""

    def __init__(self) -> None:
        self.signum: int | None = None
        self._previous: dict[int, Any] = {}

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        global _last_signal
        _last_signal = signum
        if self.signum is not None:
            raise Stopped(signum)
        self.signum = signum

    def install(self) -> Self:
        if _in_main_thread():
            for signum in _handled:
                self._previous[signum] = signal.signal(signum, self._handle)
        return self

    def restore(self) -> None:
        for signum, handler in self._previous.items():
            if handler is not None:
                signal.signal(signum, handler)
        self._previous.clear()

    def __enter__(self) -> Self:
        return self.install()

    def __exit__(self, *exc: object) -> None:
        self.restore()

    @property
    def requested(self) -> bool:
        return self.signum is not None or any(condition() for condition in _conditions)

    def stopped(self) -> Stopped:
        """What the loop raises once it has saved."""
        return Stopped(self.signum, saved=True)


def _raise_stopped(signum: int, frame: FrameType | None) -> None:
    global _last_signal
    _last_signal = signum
    raise Stopped(signum)


@contextlib.contextmanager
def interrupting() -> Iterator[None]:
    """Meanwhile SIGTERM and SIGHUP raise :class:`Stopped`, as Ctrl-C raises
    KeyboardInterrupt: code that already stops cleanly on Ctrl-C (a sweep's parent) then stops
    the same way for a scheduler. A command's whole run: it forgets earlier signals."""
    global _last_signal
    _last_signal = None
    previous: dict[int, Any] = {}
    if _in_main_thread():
        for signum in STOP_SIGNALS:
            previous[signum] = signal.signal(signum, _raise_stopped)
    try:
        yield
    finally:
        for signum, handler in previous.items():
            if handler is not None:
                signal.signal(signum, handler)


@contextlib.contextmanager
def shielded() -> Iterator[None]:
    """Block the stop signals in this thread meanwhile. Processes started inside inherit the
    mask (through fork, and exec too), so a signal to the whole process group does not reach
    them; the parent, which gets it, stops them in order. None is lost here: a signal for this
    process waits, or another thread takes it."""
    old = signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def unshield() -> None:
    """In a child started :func:`shielded`, once its own handlers are in place."""
    signal.pthread_sigmask(signal.SIG_UNBLOCK, STOP_SIGNALS)


def orphaned(parent_pid: int) -> bool:
    """Whether the parent has died (this process was given to another)."""
    return os.getppid() != parent_pid


def die_with_parent(parent_pid: int, signum: int = signal.SIGTERM) -> bool:
    """Ask the kernel for ``signum`` when the parent dies, however it dies (Linux's
    ``PR_SET_PDEATHSIG``; False elsewhere, where the caller's poll of :func:`orphaned` is all).
    A parent already gone by now is told by sending ``signum`` at once. It comes as each
    thread of the parent ends (the child passes to the next): act on it once
    :func:`orphaned` says so."""
    ok = False
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            ok = libc.prctl(_PR_SET_PDEATHSIG, int(signum), 0, 0, 0) == 0
        except (OSError, AttributeError):
            ok = False
    if orphaned(parent_pid):
        os.kill(os.getpid(), signum)
    return ok


def watch_parent(parent_pid: int, on_orphaned: Callable[[], bool],
                 every: float = PARENT_POLL_S) -> threading.Thread:
    """A daemon thread calling ``on_orphaned()`` every ``every`` seconds once the parent has
    died, until it returns True: for a process that no signal can end in order (one blocked
    reading a queue its dead parent fed)."""

    def loop() -> None:
        while True:
            threading.Event().wait(every)
            if orphaned(parent_pid) and on_orphaned():
                return

    thread = threading.Thread(target=loop, name="explab-parent-watch", daemon=True)
    thread.start()
    return thread


def guard_pool_worker(stop: Any, busy: Callable[[], bool]) -> tuple[int, ...]:
    """A pool worker (``multiprocessing``'s child) that stops when its parent asks (``stop``,
    a shared event: a signal may reach the parent alone) or dies: a run in progress saves and
    returns at its next update; an idle worker exits. It polls rather than take
    ``PR_SET_PDEATHSIG``, which comes once per thread of the dying parent: a second signal
    would stop the run at once, unsaved. SIGTERM keeps its default here: it is how the pool
    itself ends a worker (a broken pool's ``terminate``), which must not look like a stop the
    user asked for; a scheduler's SIGTERM reaches the parent, which sets ``stop``. Returns
    the signals the worker takes as Ctrl-C."""
    import multiprocessing as mp

    global _handled
    _handled = tuple(s for s in STOP_SIGNALS if s != signal.SIGTERM)
    parent = mp.parent_process()
    parent_pid = parent.pid if parent is not None and parent.pid else os.getppid()
    add_stop_condition(stop.is_set)
    add_stop_condition(lambda: orphaned(parent_pid))

    def on_orphaned() -> bool:
        stop.set()
        if busy():
            return False
        os._exit(0)  # idle in the pool's queue, which nothing will ever feed again

    watch_parent(parent_pid, on_orphaned)
    return _handled
