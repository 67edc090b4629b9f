"""Python environments stepped on several cores: a share in this process, the rest in workers.

Gymnasium's ``AsyncVectorEnv`` runs one process per environment, so with 8 envs on 2 cores
every step pays 8 round trips and the context switches between them (it halves MiniGrid's
env-only speed here). :class:`SplitVectorEnv` instead gives each of ``num_workers`` processes
a contiguous block of envs, stepped there as a ``SyncVectorEnv``, and steps the first block
itself while the workers step theirs: one round trip per worker and step, and the main
process's share costs no IPC at all. Each side polls its pipe for a moment before it blocks,
since a blocked reader's wake-up costs tens of microseconds on a VM. On this project's 2-core
VM it trains 1.10-1.19x faster than ``sync`` (``benchmarks/speed/split_env.py``); a pipe round trip
(75-300 us here, ``benchmarks/archive/pipe_rtt.py``) and the VM's 1.6x for two cores
(``benchmarks/archive/two_cores.py``) keep it from 2x.

Env ``i`` is seeded ``seed + i`` and autoresets on the same step, exactly as in the
``SyncVectorEnv`` it replaces, so both give the same observations, rewards and infos
(``tests/envs/test_workers.py`` checks it). ``call``, ``get_attr`` and ``set_attr`` reach every env in
order, which the trainer's exact resume (pickled env states) relies on.

A worker lives no longer than this process: it starts shielded from the signals a process group
gets (the trainer, which gets them too, saves and then closes it), ends on the signal Linux
sends when this process dies, and otherwise notices within a second (``core/stopping.py``).
"""

from __future__ import annotations

import itertools
import multiprocessing as mp
import os
import signal
import sys
import time
import traceback
from collections.abc import Callable, Sequence
from functools import partial
from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, SyncVectorEnv

from explab.core.stopping import PARENT_POLL_S, die_with_parent, orphaned, shielded, unshield
from explab.envs import usable_cores


def default_num_workers() -> int:
    """One worker per usable core beyond this process's."""
    return max(1, usable_cores() - 1)


# How long a side polls its pipe before it blocks in recv(): a blocked reader costs a wake-up
# (tens of microseconds on a VM) when the message comes; polling costs its core meanwhile.
SPIN_S = 0.002  # a worker, between commands (an update's learning takes far longer)
REPLY_SPIN_S = 0.05  # this process, for a reply: it has nothing else to do meanwhile


def _spin(conn: Any, seconds: float) -> None:
    deadline = time.perf_counter() + seconds
    while not conn.poll() and time.perf_counter() < deadline:
        pass


def _blocks(n: int, parts: int) -> list[tuple[int, int]]:
    """``parts`` contiguous ``[start, stop)`` ranges covering ``range(n)``, sizes within one."""
    bounds = np.linspace(0, n, parts + 1).round().astype(int)
    return [(int(a), int(b)) for a, b in itertools.pairwise(bounds)]


class _Spaces(NamedTuple):
    """What a worker tells this process of its envs (all there are, with vectorization=worker)."""

    single_observation_space: gym.Space
    single_action_space: gym.Space
    metadata: dict[str, Any]
    render_mode: str | None


def _on_stop_signal(parent_pid: int, signum: int, frame: Any) -> None:
    # While the parent lives it decides when to stop (it got the signal too), then closes us;
    # after its death (the signal PR_SET_PDEATHSIG sends) this ends us, closing the envs.
    if orphaned(parent_pid):
        raise SystemExit(0)


def _worker(conn: Any, fns: list[Callable[[], gym.Env]], parent_pid: int, spin_s: float = SPIN_S) -> None:
    # Ctrl-C reaches the whole process group; the trainer decides when to stop, then closes us.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    for signum in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(signum, partial(_on_stop_signal, parent_pid))
    die_with_parent(parent_pid)
    unshield()
    envs = None
    try:
        envs = SyncVectorEnv(fns, autoreset_mode=AutoresetMode.SAME_STEP)
        conn.send(("ok", _Spaces(envs.single_observation_space, envs.single_action_space,
                                 dict(envs.metadata), envs.render_mode)))
        while True:
            _spin(conn, spin_s)
            while not conn.poll(PARENT_POLL_S):
                if orphaned(parent_pid):  # where no signal came (not Linux)
                    return
            cmd, arg = conn.recv()
            if cmd == "step":
                out: Any = envs.step(arg)
            elif cmd == "reset":
                out = envs.reset(**arg)
            elif cmd == "call":
                name, args, kwargs = arg
                out = envs.call(name, *args, **kwargs)
            elif cmd == "get_attr":
                out = envs.get_attr(arg)
            elif cmd == "set_attr":
                envs.set_attr(*arg)
                out = None
            elif cmd == "close":
                conn.send(("ok", None))
                break
            else:  # pragma: no cover - only this module sends commands
                raise ValueError(f"unknown command {cmd!r}")
            conn.send(("ok", out))
    except (EOFError, KeyboardInterrupt, BrokenPipeError):
        pass
    except Exception:  # noqa: BLE001 - sent back, raised in the main process with its traceback
        try:
            conn.send(("error", traceback.format_exc()))
        except (BrokenPipeError, OSError):
            pass
    finally:
        if envs is not None:
            envs.close()
        conn.close()


def merge_infos(infos: Sequence[dict[str, Any]], sizes: Sequence[int]) -> dict[str, Any]:
    """One vector info from the blocks' infos, in Gymnasium's layout: a key some blocks lack
    gets zeros (``None`` for objects) there, and its ``_key`` mask ``False``."""
    keys: list[str] = []
    for info in infos:
        keys += [k for k in info if k not in keys]
    out: dict[str, Any] = {}
    for k in keys:
        parts = [info.get(k) for info in infos]
        template = next(p for p in parts if p is not None)
        if isinstance(template, dict):
            out[k] = merge_infos([p if p is not None else {} for p in parts], sizes)
            continue
        template = np.asarray(template)
        filled = []
        for p, n in zip(parts, sizes):
            if p is None:
                p = np.zeros((n, *template.shape[1:]), dtype=template.dtype)
                if template.dtype == object:
                    p[...] = None
            filled.append(np.asarray(p))
        out[k] = np.concatenate(filled)
    return out


class SplitVectorEnv(gym.vector.VectorEnv):
    """``num_envs`` envs in ``num_workers + 1`` contiguous blocks: block 0 here, one block per
    worker process (see the module docstring)."""

    def __init__(
        self, env_fns: Sequence[Callable[[], gym.Env]], num_workers: int | None = None,
        context: str | None = None, local: bool = True,
    ) -> None:
        n = len(env_fns)
        if num_workers is None:
            num_workers = default_num_workers()
        if local:
            num_workers = max(0, min(int(num_workers), n - 1))
            self.blocks = _blocks(n, num_workers + 1)
            remote = self.blocks[1:]
        else:  # vectorization=worker: every block in a worker, none here
            num_workers = max(1, min(int(num_workers), n))
            self.blocks = remote = _blocks(n, num_workers)
        self.num_envs = n
        self.sizes = [b - a for a, b in self.blocks]
        self.local: SyncVectorEnv | None = None
        if local:
            a, b = self.blocks[0]
            self.local = SyncVectorEnv(list(env_fns[a:b]), autoreset_mode=AutoresetMode.SAME_STEP)
        if context is None:
            context = "fork" if sys.platform.startswith("linux") else "spawn"
        ctx = mp.get_context(context)
        self.conns: list[Any] = []
        self.procs: list[Any] = []
        self.remote = remote
        # Polling before blocking pays where each side has a core of its own (split). With
        # vectorization=worker this process's collector shares the workers' core (overlap),
        # where a poll would take the core from the side it waits for.
        self.spin_s, self.reply_spin_s = (SPIN_S, REPLY_SPIN_S) if local else (0.0, 0.0)
        self.closed = False
        try:
            for a, b in remote:
                parent, child = ctx.Pipe()
                proc = ctx.Process(target=_worker, args=(child, list(env_fns[a:b]), os.getpid(), self.spin_s),
                                   daemon=True)
                with shielded():
                    proc.start()
                child.close()
                self.conns.append(parent)
                self.procs.append(proc)
            first = [self._receive(conn) for conn in self.conns]
        except BaseException:
            self.close()
            raise
        spaces = self.local if self.local is not None else first[0]
        self.single_observation_space = spaces.single_observation_space
        self.single_action_space = spaces.single_action_space
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, n)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, n)
        self.metadata = {**spaces.metadata, "autoreset_mode": AutoresetMode.SAME_STEP}
        self.render_mode = spaces.render_mode

    # ------------------------------------------------------------------------------ wire
    def _receive(self, conn: Any) -> Any:
        try:
            _spin(conn, self.reply_spin_s)
            status, out = conn.recv()
        except EOFError:
            raise RuntimeError("an environment worker process died; see its output above") from None
        if status == "error":
            raise RuntimeError(f"an environment worker failed:\n{out}")
        return out

    # ------------------------------------------------------------------------------- API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        args = [{"seed": None if seed is None else seed + a, "options": options} for a, _ in self.remote]
        for conn, arg in zip(self.conns, args):
            conn.send(("reset", arg))
        local = [] if self.local is None else [self.local.reset(seed=seed, options=options)]
        results = [*local, *(self._receive(conn) for conn in self.conns)]
        obs = np.concatenate([r[0] for r in results])
        return obs, merge_infos([r[1] for r in results], self.sizes)

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
        actions = np.asarray(actions)
        for conn, (a, b) in zip(self.conns, self.remote):
            conn.send(("step", actions[a:b]))
        local = []
        if self.local is not None:
            a, b = self.blocks[0]
            local = [self.local.step(actions[a:b])]
        results = [*local, *(self._receive(conn) for conn in self.conns)]
        obs, rew, term, trunc = (np.concatenate([r[i] for r in results]) for i in range(4))
        return obs, rew, term, trunc, merge_infos([r[4] for r in results], self.sizes)

    def call(self, name: str, *args: Any, **kwargs: Any) -> tuple[Any, ...]:
        for conn in self.conns:
            conn.send(("call", (name, args, kwargs)))
        local = () if self.local is None else self.local.call(name, *args, **kwargs)
        return tuple(local) + tuple(x for conn in self.conns for x in self._receive(conn))

    def get_attr(self, name: str) -> tuple[Any, ...]:
        for conn in self.conns:
            conn.send(("get_attr", name))
        local = () if self.local is None else self.local.get_attr(name)
        return tuple(local) + tuple(x for conn in self.conns for x in self._receive(conn))

    def set_attr(self, name: str, values: Any) -> None:
        if not isinstance(values, (list, tuple)):
            values = [values] * self.num_envs
        if len(values) != self.num_envs:
            raise ValueError(f"set_attr needs one value per env ({self.num_envs}), got {len(values)}")
        values = list(values)
        for conn, (a, b) in zip(self.conns, self.remote):
            conn.send(("set_attr", (name, values[a:b])))
        if self.local is not None:
            a, b = self.blocks[0]
            self.local.set_attr(name, values[a:b])
        for conn in self.conns:
            self._receive(conn)

    def close_extras(self, **kwargs: Any) -> None:
        for conn in self.conns:
            try:
                conn.send(("close", None))
                if conn.poll(5):  # a worker stuck in an env is terminated below
                    conn.recv()
            except (BrokenPipeError, EOFError, OSError):
                pass
        for proc in self.procs:
            proc.join(timeout=5)
            if proc.is_alive():  # pragma: no cover - a worker stuck in an env
                proc.terminate()
        for conn in self.conns:
            conn.close()
        if self.local is not None:
            self.local.close()
