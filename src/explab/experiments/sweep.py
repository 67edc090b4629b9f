"""Studies: a paper's table and figures as a grid of runs, swept by one command and reported
as one page (:mod:`explab.analysis.report`). The study itself is :mod:`explab.study.model`;
this module plans a sweep (which cells to skip, restore, start, resume or extend, in waves) and
hands the runs to :mod:`explab.experiments.runners` or :mod:`explab.experiments.ray_runner`.

A study is a base config, its groups (the table's columns: one environment each), its methods
(the rows: a config fragment each), optional extra cells (an ablation), two budgets (the
paper's and a reduced one this machine can run) and the paper's numbers. Each cell and seed
trains into ``<root>/<study>/<group>/<method>/seed_<k>``. A sweep resumes every cell that has
a checkpoint and extends a finished one to a larger budget (``--resume total_steps=``), so the
reduced budget's runs are the first part of the full budget's and an interrupted sweep goes on
where it stopped, on this machine or on a Ray cluster.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from explab.config import build_config, deep_merge, parse_overrides
from explab.core.runlock import refuse_if_locked
from explab.envs import usable_cores
from explab.errors import ConfigError
from explab.experiments.ray_runner import sweep_ray
from explab.experiments.runners import Job, Keep, run_cell, sweep_pool
from explab.experiments.sweep_progress import SweepProgress
from explab.study.archive import archived, restore_run
from explab.study.model import Cell, Study
from explab.study.status import cell_status, reached, scaled_eval, settings_changed


def _keep(study: Study, cell: Cell, archive: str | Path | None) -> Keep | None:
    if archive is None:
        return None
    return Keep(study.run_dir(cell, archive), 500 if study.metric == "return" else None,
                 tuple(study.train_columns()), study.final_checkpoint)


def _sequential_threads(data: dict[str, Any]) -> int:
    """Torch threads for a run of ``--jobs 1``: every core, or the ``torch_threads=N`` the user
    gave. The override matters when something else shares the machine: with more OpenMP
    threads than free cores, the thesis CNN's convolutions ran 50x slower (5,000 -> 100
    steps/s) beside one other busy process on this 2-core machine. An overlap run's learner
    has one core (its collector and env workers have the rest): one thread, unless given
    (two trained SGEM at 695 steps/s against 966 with one)."""
    if data.get("torch_threads") is not None:
        return int(data["torch_threads"])
    return 1 if build_config(data).overlap else usable_cores()  # typed: 'false' is false


def sweep(
    study: Study,
    budget: str | int = "reduced",
    seeds: Sequence[int] | None = None,
    only: Sequence[str] = (),
    root: str | Path = "runs/studies",
    jobs: int = 1,
    ray_address: str | None = None,
    overrides: Sequence[str] = (),
    dry_run: bool = False,
    log: Callable[[str], None] = print,
    budget_scale: float = 1.0,
    progress_every: float = 300.0,
    archive: str | Path | None = None,
) -> list[dict[str, Any]]:
    """Run every cell to the budget. Cells already there are skipped; the others start or
    resume. ``jobs`` runs go side by side in local processes (one torch thread each, each
    pinned to a core of its own, envs stepped in the run's own process when ``jobs`` > 1);
    ``ray_address`` sends each run to a
    Ray cluster instead (``"auto"``, ``"local"`` for a Ray instance on this machine, or
    ``ray://host:port``), where ``root`` must be storage that every node sees. A cell that
    warm-starts from another cell (``Method.init_from``) runs in a later wave than it when
    both run in this sweep, and in the first wave when its source has already run. Every
    ``progress_every`` seconds, and as each run ends, one line says how many runs are done,
    running and left, and about how long the rest will take. With ``archive``, cells it holds
    at the budget are done, and each run is archived there at every checkpoint and when it
    finishes (:mod:`explab.study.archive`); a Ray run, whose node may not see it, only
    when it finishes."""
    if jobs < 1:
        raise ConfigError(f"--jobs must be at least 1, got {jobs}")
    cells = study.cells(seeds, only)
    keys = {(c.key, c.seed) for c in cells}
    todo: list[Job] = []
    targets: dict[Path, int] = {}
    stale: list[str] = []
    for cell in cells:
        steps = study.budget(budget, cell.group, budget_scale)
        data = deep_merge(scaled_eval(study.config_dict(cell, steps, root), budget_scale),
                           parse_overrides(list(overrides)))
        if jobs > 1 or ray_address is not None:  # a core per run: no workers, no collector
            data.setdefault("env", {})["vectorization"] = "sync"
            data["overlap"] = False
        if cell.method.init_from is not None:
            src = study.source_cell(cell)
            src_dir = study.run_dir(src, root)
            data["init_from"] = str(src_dir.resolve() if ray_address is not None else src_dir)
            if (src.key, src.seed) not in keys and cell_status(src_dir) is None:
                raise ConfigError(
                    f"{cell.key} seed {cell.seed} starts from {src.key} seed {src.seed}, which has "
                    f"not run under {root}: add it to --only, or run it first")
        build_config(data)  # a bad override fails here, before anything trains
        run_dir = study.run_dir(cell, root)
        if archive is not None:
            kept = study.run_dir(cell, archive)
            mark = archived(kept)
            if mark is not None and (line := settings_changed(kept, data)) is not None:
                stale.append(line)
                continue
            if mark is not None and reached(mark["step"], steps):
                log(f"  done     {cell.key} seed {cell.seed} ({mark['step']:,} steps, archived in {archive})")
                continue
        done, listed = cell_status(run_dir), False
        if archive is not None and mark is not None and mark["step"] > (done or 0):
            if dry_run:  # lists, touches nothing
                if mark.get("checkpoint"):
                    log(f"  would restore {cell.key} seed {cell.seed} from {archive} ({mark['step']:,} steps)")
                    done, listed = mark["step"], True  # the real sweep resumes from there
            else:
                refuse_if_locked(run_dir)  # never replace a run that another process is training
                if (back := restore_run(kept, run_dir)) is not None:  # a fresh machine: go on from it
                    log(f"  restored {cell.key} seed {cell.seed} from {archive} ({back:,} steps)")
                    done = back
        if done and not listed and (line := settings_changed(run_dir, data)) is not None:
            stale.append(line)
            continue
        if reached(done, steps):
            log(f"  done     {cell.key} seed {cell.seed} ({done:,} steps)")
            if (keep := _keep(study, cell, archive)) is not None:  # finished before it was archived
                keep.finished(run_dir, done)
                log(f"  archived {cell.key} seed {cell.seed} in {archive}")
            continue
        log(f"  {'resume' if done else 'start':8s} {cell.key} seed {cell.seed} "
            f"({done or 0:,} -> {steps:,} steps)  {run_dir}")
        todo.append((cell, data, run_dir))
        targets[run_dir] = steps
    if stale:
        raise ConfigError(
            "\n".join(stale) + "\nA sweep would skip or resume these runs and report their numbers "
            "as the study's. Delete them (or pass another --root / --archive) to run them again")
    waves = _waves(study, todo)
    todo = [job for wave in waves for job in wave]
    if dry_run or not todo:
        return []
    watch = SweepProgress(targets, log, progress_every)
    cells_of = {run_dir: cell for cell, _, run_dir in todo}

    def finished(result: dict[str, Any]) -> None:
        run_dir = Path(result["run_dir"])
        run_dir = next((d for d in cells_of if d.resolve() == run_dir.resolve()), run_dir)
        step = cell_status(run_dir)
        if archive is not None and not result.get("stopped") and reached(step, targets[run_dir]):
            _keep(study, cells_of[run_dir], archive).finished(run_dir, step)
        if not result.get("stopped"):  # a stop returns every queued run at once: no line each
            watch.report()

    results: list[dict[str, Any]] = []
    try:
        for wave in waves:
            if not wave:
                continue
            if ray_address is not None:
                results += sweep_ray(wave, ray_address, log, finished)
            elif jobs == 1:
                for cell, data, run_dir in wave:
                    results.append(run_cell(data, str(run_dir), _sequential_threads(data),
                                             _keep(study, cell, archive)))
                    finished(results[-1])
            else:
                results += sweep_pool(wave, jobs, log, finished,
                                       [_keep(study, cell, archive) for cell, _, _ in wave])
    finally:
        watch.close()
    return results


def _waves(study: Study, todo: list[Job]) -> list[list[Job]]:
    """The runs grouped so that each run's warm-start source, when it runs in this sweep too,
    is in an earlier group. A cell whose source has already run starts in the first group, so
    no core waits for runs it does not need."""
    pending = {(cell.key, cell.seed): cell for cell, _, _ in todo}

    def depth(cell: Cell, seen: frozenset[tuple[str, int]] = frozenset()) -> int:
        if cell.method.init_from is None:
            return 0
        src = study.source_cell(cell)
        key = (src.key, src.seed)
        if key not in pending:
            return 0
        if key in seen:
            raise ConfigError(f"{cell.key} seed {cell.seed}: its init_from chain loops back to "
                              f"{src.key}; a warm start needs a source that starts from elsewhere")
        return 1 + depth(pending[key], seen | {key})

    waves: list[list[Job]] = []
    for job in todo:
        d = depth(job[0])
        waves.extend([] for _ in range(d + 1 - len(waves)))
        waves[d].append(job)
    return waves

