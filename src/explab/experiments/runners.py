"""How a sweep's runs are run: one cell trained to its budget (:func:`run_cell`), in this
process or on a local pool of processes, each pinned to a core of its own and started again
when a worker dies (:func:`sweep_pool`). Ray is :mod:`explab.experiments.ray_runner`."""

from __future__ import annotations

import multiprocessing as mp
import os
import shutil
import signal
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from explab.config import build_config
from explab.core.runlock import refuse_if_locked
from explab.core.stopping import guard_pool_worker
from explab.errors import ExplabError
from explab.study import archive as run_archive
from explab.study.model import Cell
from explab.study.status import cell_status
from explab.training import trainer as trainers

Job = tuple[Cell, dict[str, Any], Path]


@dataclass(frozen=True)
class Keep:
    """Where and how one cell's run is archived (picklable, for a pool worker)."""

    dest: Path
    max_rows: int | None
    columns: tuple[str, ...]
    final_checkpoint: bool = True

    def finished(self, run_dir: Path, step: int) -> None:
        run_archive.archive_run(run_dir, self.dest, step, max_rows=self.max_rows, columns=self.columns,
                    checkpoint=self.final_checkpoint)

    def progress(self, run_dir: Path, step: int) -> None:
        run_archive.archive_progress(run_dir, self.dest, step, max_rows=self.max_rows, columns=self.columns)


def run_cell(data: dict[str, Any], run_dir: str, torch_threads: int,
             keep: Keep | None = None) -> dict[str, Any]:
    """Train one cell to ``data['total_steps']``: start it, or resume and extend it. With
    ``keep`` (:func:`explab.experiments.sweep._keep`), the run's progress is archived at each checkpoint."""
    path = Path(run_dir)
    resume = (path / "checkpoints" / "latest.pt").is_file()
    if resume:
        # how the cell runs now, typed by the config (a command-line `overlap=false` is the
        # string 'false' in ``data``), replaces how it ran before: these settings change the
        # speed, not what is learnt
        now = build_config(data)
        cfg = trainers.resume_config(path, [f"total_steps={data['total_steps']}", "progress=false",
                                   f"torch_threads={torch_threads}",
                                   f"env.vectorization={now.env.vectorization}",
                                   f"overlap={str(now.overlap).lower()}"])
    else:
        refuse_if_locked(path)  # never clear a run that another process is training
        if (path / "config.yaml").is_file():  # started, killed before its first checkpoint
            shutil.rmtree(path)
        cfg = build_config(data, overrides=["progress=false", f"torch_threads={torch_threads}"])
    trainer = trainers.Trainer(cfg, run_dir=path, resume=resume)
    try:
        result = trainer.train(on_checkpoint=None if keep is None else
                               lambda t: keep.progress(path, t.global_step))
    except KeyboardInterrupt:
        if _STOP is None:  # one run in this process: Ctrl-C ends the sweep, as it ends a run
            raise
        _STOP.set()  # a pool worker: the run saved a checkpoint; the others will stop too
        return {"run_dir": str(path), "step": trainer.global_step, "stopped": True}
    finally:
        trainer.close()
    return {"run_dir": str(path), "step": trainer.global_step, **result}



#: set in a pool worker: when it is set, runs not yet started return at once
_STOP: Any = None
#: whether this pool worker is in a run (Ctrl-C then interrupts it; between runs it only stops)
_RUNNING = False


def _run_pooled(data: dict[str, Any], run_dir: str, keep: Keep | None = None) -> dict[str, Any]:
    global _RUNNING
    if _STOP is not None and _STOP.is_set():
        return {"run_dir": run_dir, "step": cell_status(Path(run_dir)) or 0, "stopped": True}
    _RUNNING = True
    try:
        return run_cell(data, run_dir, 1, keep)
    except KeyboardInterrupt:  # before its training loop took Ctrl-C over: nothing to save
        _STOP.set()
        return {"run_dir": run_dir, "step": cell_status(Path(run_dir)) or 0, "stopped": True}
    finally:
        _RUNNING = False



#: times the local pool is started again after one of its workers died (killed, out of memory)
POOL_RETRIES = 3


def sweep_pool(todo: list[Job], jobs: int, log: Callable[[str], None],
               finished: Callable[[dict[str, Any]], None],
               keeps: Sequence[Keep | None] | None = None) -> list[dict[str, Any]]:
    """The runs on a pool of ``jobs`` processes. A worker that dies breaks the pool (the
    other workers are stopped too): the runs not finished are sent to a new pool and resume
    from their last checkpoints, so a killed run loses only the steps since its last one."""
    ctx = mp.get_context("spawn")
    stop = ctx.Event()
    results: dict[int, dict[str, Any]] = {}
    left = list(range(len(todo)))
    for attempt in range(POOL_RETRIES + 1):
        slots = ctx.Value("i", 0)
        with ProcessPoolExecutor(min(jobs, len(left)), mp_context=ctx, initializer=_init_worker,
                                 initargs=(slots, stop)) as pool:
            futures = {pool.submit(_run_pooled, todo[i][1], str(todo[i][2]),
                                   keeps[i] if keeps is not None else None): i for i in left}
            pending = set(futures)
            while pending:
                try:
                    done, pending = wait(pending, return_when=FIRST_COMPLETED)
                except KeyboardInterrupt:
                    # Ctrl-C reaches the workers too: each running run finishes its update and
                    # saves a checkpoint; the ones not started return at once. Wait for them.
                    stop.set()
                    log("stopping: each running run saves a checkpoint; `explab sweep` again resumes them")
                    continue
                for future in done:
                    try:
                        results[futures[future]] = future.result()
                    except BrokenProcessPool:
                        continue
                    finished(results[futures[future]])
        left = [i for i in left if i not in results]
        if not left or stop.is_set():
            break
        if attempt < POOL_RETRIES:
            log(f"a worker died: {len(left)} runs go to a new pool and resume from their checkpoints")
    if left and not stop.is_set():
        raise ExplabError(f"sweep: workers kept dying ({POOL_RETRIES + 1} pools); {len(left)} runs "
                          "did not finish. `explab sweep` again resumes them")
    ordered = [results[i] for i in sorted(results)]
    stopped = [r for r in ordered if r.get("stopped")] + [todo[i] for i in left]
    if stopped:
        raise KeyboardInterrupt(f"sweep stopped; {len(stopped)} runs to resume")
    return ordered


def _init_worker(slots: Any, stop: Any) -> None:
    """Pin this pool worker, and every process it starts (env workers, a game's engine), to a
    core of its own, round robin: runs side by side then never share a core, and a process
    never waits for one it woke on the other core (costly on a VM; see vizdoom.pin_cores)."""
    global _STOP
    _STOP = stop

    def on_sigint(signum: int, frame: Any) -> None:
        stop.set()
        if _RUNNING:  # a run's training loop installs its own handler; this is before it
            raise KeyboardInterrupt

    # a terminal's SIGHUP as Ctrl-C; `stop` set by the parent (a SIGTERM), or its death, too
    for signum in guard_pool_worker(stop, lambda: _RUNNING):
        signal.signal(signum, on_sigint)
    with slots.get_lock():
        slot = slots.value
        slots.value += 1
    if hasattr(os, "sched_getaffinity"):
        cores = sorted(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {cores[slot % len(cores)]})

