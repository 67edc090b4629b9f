"""Archived one-off (issue 43): a pipe round trip costs 75 us (an int) to 295 us (one block's step
results) here; cited in docs/performance.md and src/explab/envs/workers.py.

Round trips through a multiprocessing pipe to a forked echo process, and the pickling they
include: an int, one block's actions, and one block's step results (4 MiniGrid envs)::

    python benchmarks/archive/pipe_rtt.py
"""

from __future__ import annotations

import multiprocessing as mp
import pickle
import time
from typing import Any

import numpy as np


def echo(conn: Any) -> None:
    while (msg := conn.recv()) is not None:
        conn.send(msg)


if __name__ == "__main__":
    ctx = mp.get_context("fork")
    parent, child = ctx.Pipe()
    proc = ctx.Process(target=echo, args=(child,))
    proc.start()
    step = (np.zeros((4, 7, 7, 3), np.uint8), np.zeros(4), np.zeros(4, bool), np.zeros(4, bool),
            {"agent_pos": np.zeros((4, 2), int), "_agent_pos": np.ones(4, bool)})
    for name, payload in (("an int", 1), ("4 actions", np.zeros(4, int)), ("a step's arrays", step)):
        t0 = time.perf_counter()
        for _ in range(2000):
            parent.send(payload)
            parent.recv()
        rtt = (time.perf_counter() - t0) / 2000 * 1e6
        t0 = time.perf_counter()
        for _ in range(2000):
            pickle.loads(pickle.dumps(payload))
        pick = (time.perf_counter() - t0) / 2000 * 1e6
        print(f"{name}: round trip {rtt:.0f} us, of which pickling + unpickling {pick:.0f} us")
    parent.send(None)
    proc.join()
