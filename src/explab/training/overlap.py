"""Collecting the next rollout while the learner trains on this one (``overlap=true``).

On 2 cores an on-policy update leaves the envs idle while it learns, and the learner idle
while the envs step. With ``overlap`` a forked collector process runs the trainer's own
``collect`` into a rollout buffer in shared memory, with a copy of the policy whose weights
are those from before the update that runs meanwhile in this process: a policy lag of one
update, Sample Factory's double-buffered sampling. A2C's gradient takes the lagged rollout as
on-policy; PPO's ratio is taken against the stored log-probs, so it corrects for the lag.

Why a process and not a thread: torch's kernels release the GIL, but the acting loop and the
learner's many small ops hold it between kernels; as two threads, collection ran 2.1x and the
update 1.4x slower than each alone, and the pair was slower than taking turns
(docs/performance.md).

Overlap needs ``vectorization=worker``: every env steps in a worker process, which the
collector reaches through the pipes it inherited and this process through the same pipes
while the collector is idle (a checkpoint reads the envs' states so). After each rollout it sends back what the trainer keeps of it (the observation, recurrent
state and episode counters, finished episodes, probe cells, final observations), so this
process's trainer is always the collector's state at the last rollout's end. Checkpoints,
evaluations and stops fall between updates with nothing in flight. A resumed overlap run goes
on from its checkpoint, not bit for bit as an unbroken one would (the lag starts again).
"""

from __future__ import annotations

import copy
import multiprocessing as mp
import os
import signal
import traceback
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
import torch

from explab.agents.base import Learner
from explab.core.rollout import RolloutBuffer
from explab.core.stopping import die_with_parent, shielded
from explab.envs.vector import initial_cores

if TYPE_CHECKING:
    from explab.training.trainer import Trainer


class Rollout(NamedTuple):
    """A collected rollout and what its update needs of the moment it ended."""

    buf: RolloutBuffer
    state0: Any  # the recurrent state it began with
    obs: torch.Tensor  # the observation after its last step
    starts: torch.Tensor
    state: Any  # the recurrent state after its last step
    before: int  # the global step before it was collected


def acting_copy(learner: Learner, seed: int) -> Learner:
    """A learner that shares everything with ``learner`` but its policy's weights: the
    behaviour policy of the collector. It samples from a generator of its own, whose state
    the collector reports, so that a run is the same from one time to the next."""
    actor = copy.copy(learner)
    actor.policy = copy.deepcopy(learner.policy)  # type: ignore[attr-defined]
    for p in actor.policy.parameters():  # type: ignore[attr-defined]
        p.requires_grad_(False)
    gen = torch.Generator(device=learner.device)
    gen.manual_seed(seed)
    actor.policy.actor.generator = gen  # type: ignore[attr-defined]
    return actor


def sync_weights(actor: Learner, learner: Learner) -> None:
    """The learner's current weights into the acting copy (between updates)."""
    with torch.no_grad():
        for dst, src in zip(actor.policy.state_dict().values(),  # type: ignore[attr-defined]
                            learner.policy.state_dict().values()):  # type: ignore[attr-defined]
            dst.copy_(src)


def _shared(buf: RolloutBuffer) -> dict[str, torch.Tensor]:
    """The buffer's tensors moved to shared memory, by name: the learner re-points the
    buffer at them before each update, since an update may replace a field (the reward
    normaliser's output)."""
    out = {}
    for name in RolloutBuffer._TENSORS:
        t = getattr(buf, name)
        t.share_memory_()
        out[name] = t
    return out


class _CellSink:
    """Stands in for the visit tracker in the collector: the cells go back to the learner."""

    def __init__(self) -> None:
        self.cells: list[tuple[np.ndarray, np.ndarray]] = []

    def record(self, cells: np.ndarray, steps: np.ndarray) -> None:
        self.cells.append((cells, steps))


def _placement(envs: Any) -> tuple[set[int], set[int]] | None:
    """(the collector's cores, the learner's) where the env workers are pinned to some of the
    cores (a suite's ``pin_cores``, :func:`explab.envs.vector.pin_to_core`, with
    ``vectorization=worker``): the collector joins them (it
    acts while they wait, and waits while they step) and the learner gets the rest. None:
    nothing is pinned, the OS places the processes."""
    procs = getattr(envs, "procs", None)
    if not procs or not hasattr(os, "sched_getaffinity"):
        return None
    every = set(initial_cores())  # the cores before any pin
    try:
        env_cores = set().union(*(os.sched_getaffinity(p.pid) for p in procs))
    except OSError:  # a worker gone: the error comes at its first step
        return None
    if not env_cores or env_cores >= every:
        return None
    return env_cores, every - env_cores


def _serve(trainer: Trainer, conn: Any, theirs: Any, parent_pid: int, cores: set[int] | None) -> None:
    """The collector's loop: a rollout per ``collect`` command, reported back."""
    theirs.close()  # the learner's end, inherited: without it, its death is an EOF here
    for signum in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(signum, signal.SIG_IGN)  # the learner decides when to stop, then closes us
    # The learner's death (SIGKILL, the OOM killer) ends the collector: it holds nothing
    # that a checkpoint needs, and its SIGTERM is ignored above.
    die_with_parent(parent_pid, signal.SIGKILL)
    # One thread: the acting batch is small, and an OpenMP pool that the learner had started
    # before the fork is not there in this copy (its first parallel region would hang).
    torch.set_num_threads(1)
    if cores is not None:
        os.sched_setaffinity(0, cores)
    sink = _CellSink()
    if trainer.visits is not None:
        trainer.visits = sink  # type: ignore[assignment]
    buffers = [trainer.buffer, trainer.spare_buffer]
    try:
        while True:
            cmd, arg = conn.recv()
            if cmd == "collect":
                buf = buffers[arg]
                trainer.pending_episodes = []
                sink.cells = []
                trainer.collect(buf, trainer.actor)
                conn.send(("ok", {
                    "obs": trainer.obs, "starts": trainer.starts, "state": trainer.state,
                    "global_step": trainer.global_step, "finished": trainer.pending_episodes,
                    "success_seen": trainer.success_seen, "episodes": trainer.episodes.state_dict(),
                    "cells": sink.cells, "final_obs": dict(buf.final_obs),
                    "rng": trainer.actor.policy.actor.generator.get_state(),  # type: ignore[attr-defined]
                }))
            elif cmd == "close":
                conn.send(("ok", None))
                return
    except (EOFError, BrokenPipeError, KeyboardInterrupt):
        pass
    except Exception:  # noqa: BLE001 - raised in the learner with this traceback
        try:
            conn.send(("error", traceback.format_exc()))
        except (BrokenPipeError, OSError):
            pass


class Collector:
    """The forked collector of an overlap run (see the module docstring)."""

    def __init__(self, trainer: Trainer) -> None:
        self.trainer = trainer
        assert trainer.spare_buffer is not None
        self.buffers = [trainer.buffer, trainer.spare_buffer]
        self.shared = [_shared(b) for b in self.buffers]
        trainer.actor.policy.share_memory()  # type: ignore[attr-defined]
        placed = _placement(trainer.envs)
        ctx = mp.get_context("fork")  # the collector is this trainer, copied: nothing is pickled
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=_serve,
                                args=(trainer, child, self.conn, os.getpid(), placed and placed[0]),
                                daemon=True, name="explab-collector")
        with shielded():
            self.proc.start()
        child.close()
        if placed is not None:
            os.sched_setaffinity(0, placed[1])
        self.busy: tuple[int, int] | None = None  # (buffer index, step before) while collecting

    def start(self, buf: RolloutBuffer) -> None:
        """Begin collecting into ``buf`` with the acting copy's weights as they are now."""
        k = self.buffers.index(buf)
        for name, t in self.shared[k].items():  # the update may have re-pointed a field
            setattr(buf, name, t)
        tr = self.trainer
        self.busy = (k, tr.global_step)
        self.state0 = None if tr.state is None else (tr.state[0].clone(), tr.state[1].clone())
        self.conn.send(("collect", k))

    def finish(self) -> Rollout:
        """Wait for the rollout; the trainer takes on the collector's state at its end."""
        assert self.busy is not None
        k, before = self.busy
        out = self._receive()
        self.busy = None
        tr, buf = self.trainer, self.buffers[k]
        buf.final_obs = out["final_obs"]
        tr.obs, tr.starts, tr.state = out["obs"], out["starts"], out["state"]
        tr.global_step = out["global_step"]
        tr.pending_episodes += out["finished"]
        tr.success_seen = out["success_seen"]
        tr.episodes.load_state_dict(out["episodes"])
        tr.actor.policy.actor.generator.set_state(out["rng"])  # type: ignore[attr-defined]
        if tr.visits is not None:
            for cells, steps in out["cells"]:
                tr.visits.record(cells, steps)
        return Rollout(buf, self.state0, tr.obs, tr.starts, tr.state, before)

    def _receive(self) -> Any:
        try:
            status, out = self.conn.recv()
        except EOFError:
            raise RuntimeError("the collector process died; see its output above") from None
        if status == "error":
            raise RuntimeError(f"the collector process failed:\n{out}")
        return out

    def close(self) -> None:
        """End the collector (a rollout in flight is dropped: the learner never saw it)."""
        if self.proc.is_alive():
            try:
                if self.busy is not None:
                    self.conn.recv()
                self.conn.send(("close", None))
                if self.conn.poll(5):
                    self.conn.recv()
            except (BrokenPipeError, EOFError, OSError):
                pass
            self.proc.join(timeout=5)
            if self.proc.is_alive():  # pragma: no cover - stuck in an env
                self.proc.terminate()
        self.conn.close()
