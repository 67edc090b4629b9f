"""A ViZDoom engine's life outside the env: the install check, and a reaper so that no engine
process outlives the process that drives it."""

from __future__ import annotations

import os
from typing import Any

from explab.core.stopping import shielded
from explab.errors import ConfigError

INSTALL = "pip install 'explab[vizdoom]'"


def require_vizdoom() -> Any:
    try:
        import vizdoom
    except ImportError:
        raise ConfigError(
            f"config key 'env.id': the vizdoom: suite needs the vizdoom package, which is not "
            f"installed. Install it with `{INSTALL}`"
        ) from None
    return vizdoom


# ------------------------------------------------------------- engines outlive no controller
# A game's engine is a process of its own that does not watch the process driving it: killed
# outright (kill -9, the OOM killer, a pool's terminate), that process would leave its engines
# running with parent 1. So each process that makes games starts a small reaper, shielded from
# group signals, that it tells of each engine; when the pipe to it closes or its parent
# changes, the reaper kills the engines still listed, and exits.
_REAPER = r"""
import os, select, signal
parent, engines, buf = os.getppid(), set(), ""
while os.getppid() == parent:
    if select.select([0], [], [], 1.0)[0]:
        data = os.read(0, 4096).decode()
        if not data:
            break
        buf += data
        *words, buf = buf.split(" ")
        for w in filter(None, words):
            (engines.add if w[0] == "+" else engines.discard)(int(w[1:]))
for pid in engines:
    try:
        with open(f"/proc/{pid}/comm") as fh:
            if fh.read().strip() == "vizdoom":
                os.kill(pid, signal.SIGKILL)
    except OSError:
        pass
"""

_reaper: dict[str, Any] = {"pid": None, "proc": None, "known": set()}


def _new_engine() -> int | None:
    """The engine a game.init() just started: a child of this process named vizdoom that was
    not there before (None where there is no /proc)."""
    me, found = os.getpid(), None
    try:
        entries = [e for e in os.listdir("/proc") if e.isdigit()]
    except OSError:
        return None
    for entry in entries:
        try:
            with open(f"/proc/{entry}/stat") as fh:
                text = fh.read()
        except OSError:
            continue
        name, rest = text[text.index("(") + 1:text.rindex(")")], text[text.rindex(")") + 2:].split()
        if name == "vizdoom" and int(rest[1]) == me and int(entry) not in _reaper["known"]:
            found = int(entry)
    if found is not None:
        _reaper["known"].add(found)
    return found


def _tell_reaper(message: str) -> None:
    """Tell this process's reaper (started on first use) that an engine came or went."""
    import subprocess
    import sys

    if not message:
        return
    if _reaper["pid"] != os.getpid():  # none yet here (a forked child has its parent's)
        with shielded():
            _reaper["proc"] = subprocess.Popen([sys.executable, "-c", _REAPER], stdin=subprocess.PIPE,
                                               close_fds=True)
        _reaper["pid"] = os.getpid()
    try:
        _reaper["proc"].stdin.write(f"{message} ".encode())
        _reaper["proc"].stdin.flush()
    except (BrokenPipeError, OSError):
        pass
