"""Studies: a paper's table and figures as a grid of runs, swept by one command and reported
as one page (:mod:`explab.analysis.report`).

A study is a base config, its groups (the table's columns: one environment each), its methods
(the rows: a config fragment each), optional extra cells (an ablation), two budgets (the
paper's and a reduced one this machine can run) and the paper's numbers. Each cell and seed
trains into ``<root>/<study>/<group>/<method>/seed_<k>``. A sweep resumes every cell that has
a checkpoint and extends a finished one to a larger budget (``--resume total_steps=``), so the
reduced budget's runs are the first part of the full budget's and an interrupted sweep goes on
where it stopped, on this machine or on a Ray cluster.
"""

from __future__ import annotations

import copy
import multiprocessing as mp
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from explab.errors import ConfigError, ExplabError


@dataclass(frozen=True)
class Group:
    key: str
    label: str
    env_id: str


@dataclass(frozen=True)
class Method:
    key: str
    label: str
    preset: dict[str, Any] = field(default_factory=dict, hash=False, compare=False)


@dataclass(frozen=True)
class Cell:
    group: Group
    method: Method
    seed: int

    @property
    def key(self) -> str:
        return f"{self.group.key}/{self.method.key}"


@dataclass
class Figure:
    """One figure of the report: the methods' curves in each of some groups."""

    key: str
    title: str
    groups: tuple[str, ...]
    methods: tuple[str, ...]


@dataclass
class Study:
    name: str
    title: str
    paper: str
    base: dict[str, Any]
    groups: tuple[Group, ...]
    methods: tuple[Method, ...]
    budgets: dict[str, int]
    seeds: tuple[int, ...] = (0, 1)
    #: (group, method) cells beyond the full grid, e.g. an ablation on one group
    extra: tuple[tuple[str, Method], ...] = ()
    figures: tuple[Figure, ...] = ()
    #: the paper's numbers: (group, method) -> success ratio, for the table beside ours
    anchors: dict[tuple[str, str], float] = field(default_factory=dict)
    #: other published numbers, as lines for the report
    notes: tuple[str, ...] = ()
    #: (method, baseline) pairs whose speed-up to a 100 % success ratio the report gives,
    #: with the paper's figure for each
    speedups: dict[tuple[str, str], float] = field(default_factory=dict)
    #: the group whose first-visit maps (the lowest seed of each method) the report shows
    heatmap_group: str | None = None

    def group(self, key: str) -> Group:
        for g in self.groups:
            if g.key == key:
                return g
        raise ConfigError(_unknown("group", key, [g.key for g in self.groups], self.name))

    def method(self, key: str) -> Method:
        for m in (*self.methods, *(m for _, m in self.extra)):
            if m.key == key:
                return m
        raise ConfigError(_unknown("method", key, self.method_keys(), self.name))

    def method_keys(self) -> list[str]:
        return list(dict.fromkeys([m.key for m in self.methods] + [m.key for _, m in self.extra]))

    def cells(self, seeds: Sequence[int] | None = None, only: Sequence[str] = ()) -> list[Cell]:
        """Every (group, method, seed), seed-major, so that a sweep stopped half-way has run
        every cell once before it runs any twice. ``only`` keeps cells matching any of its
        ``group/method`` patterns (``group``, ``group/method`` or ``*/method``)."""
        pairs = [(g, m) for g in self.groups for m in self.methods]
        pairs += [(self.group(g), m) for g, m in self.extra]
        for pattern in only:
            self._check_pattern(pattern)
        if only:
            pairs = [(g, m) for g, m in pairs if any(_matches(p, g.key, m.key) for p in only)]
        return [Cell(g, m, s) for s in (self.seeds if seeds is None else seeds) for g, m in pairs]

    def _check_pattern(self, pattern: str) -> None:
        group, _, method = pattern.partition("/")
        if group != "*":
            self.group(group)
        if method and method != "*":
            self.method(method)

    def budget(self, budget: str | int) -> int:
        if isinstance(budget, int) or str(budget).isdigit():
            steps = int(budget)
            if steps <= 0:
                raise ConfigError(f"a study's budget must be a positive number of steps, got {steps}")
            return steps
        if budget not in self.budgets:
            raise ConfigError(_unknown("budget", str(budget), list(self.budgets), self.name,
                                       extra=" or a number of steps"))
        return self.budgets[budget]

    def config_dict(self, cell: Cell, steps: int, root: str | Path) -> dict[str, Any]:
        """The cell's config: the base, the method's fragment, then its env, seed and place."""
        from explab.config import _deep_merge

        data = _deep_merge(copy.deepcopy(self.base), copy.deepcopy(cell.method.preset))
        data.setdefault("env", {})["id"] = cell.group.env_id
        data.update(name=cell.method.key, seed=cell.seed, total_steps=steps,
                    run_root=str(Path(root) / self.name / cell.group.key))
        return data

    def run_dir(self, cell: Cell, root: str | Path) -> Path:
        return Path(root) / self.name / cell.group.key / cell.method.key / f"seed_{cell.seed}"


def _matches(pattern: str, group: str, method: str) -> bool:
    g, _, m = pattern.partition("/")
    return g in ("*", group) and (not m or m in ("*", method))


def _unknown(what: str, name: str, choices: list[str], study: str, extra: str = "") -> str:
    from explab.registry import did_you_mean

    return did_you_mean(what, name, choices, f"Study '{study}' has: {', '.join(choices)}{extra}",
                        n=3, show_choices=False)


STUDIES: dict[str, Callable[[], Study]] = {}


def register_study(fn: Callable[[], Study]) -> Callable[[], Study]:
    STUDIES[fn.__name__.removeprefix("study_").replace("_", "-")] = fn
    return fn


def studies() -> dict[str, Callable[[], Study]]:
    """The registered studies (the shipped ones are defined in explab.experiments.studies)."""
    import explab.experiments.studies  # noqa: F401  (registers them)

    return STUDIES


def get_study(name: str) -> Study:
    if name not in studies():
        from explab.registry import did_you_mean

        raise ConfigError(did_you_mean("study", name, STUDIES, "Run `explab list studies`"))
    return STUDIES[name]()


# ------------------------------------------------------------------------------------ running
def cell_status(run_dir: Path) -> int | None:
    """The last checkpointed step of a cell's run (None: not started)."""
    from explab.training.checkpoint import step_files

    if not (run_dir / "config.yaml").is_file():
        return None
    files = step_files(run_dir / "checkpoints")
    return files[-1][0] if files else 0


def _update_size(run_dir: Path) -> int:
    """Steps per update of a started run: a budget that is no whole number of updates ends
    within one update short of it, and the run is then as finished as it will get."""
    from explab.config import load_yaml

    try:
        saved = load_yaml(run_dir / "config.yaml")
        return int(saved["env"]["num_envs"]) * int(saved[saved["algo"]]["num_steps"])
    except (OSError, KeyError, TypeError, ValueError, ExplabError):
        return 1


def _run_cell(data: dict[str, Any], run_dir: str, torch_threads: int) -> dict[str, Any]:
    """Train one cell to ``data['total_steps']``: start it, or resume and extend it."""
    from explab.config import build_config
    from explab.training.trainer import Trainer, resume_config

    path = Path(run_dir)
    resume = (path / "checkpoints" / "latest.pt").is_file()
    if resume:
        cfg = resume_config(path, [f"total_steps={data['total_steps']}", "progress=false",
                                   f"torch_threads={torch_threads}",
                                   f"env.vectorization={data.get('env', {}).get('vectorization', 'sync')}"])
    else:
        if (path / "config.yaml").is_file():  # started, killed before its first checkpoint
            import shutil

            shutil.rmtree(path)
        cfg = build_config(data, overrides=["progress=false", f"torch_threads={torch_threads}"])
    trainer = Trainer(cfg, run_dir=path, resume=resume)
    try:
        result = trainer.train()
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


def _run_pooled(data: dict[str, Any], run_dir: str) -> dict[str, Any]:
    if _STOP is not None and _STOP.is_set():
        return {"run_dir": run_dir, "step": cell_status(Path(run_dir)) or 0, "stopped": True}
    return _run_cell(data, run_dir, 1)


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
) -> list[dict[str, Any]]:
    """Run every cell to the budget. Cells already there are skipped; the others start or
    resume. ``jobs`` runs go side by side in local processes (one torch thread each, each
    pinned to a core of its own, envs stepped in the run's own process when ``jobs`` > 1);
    ``ray_address`` sends each run to a
    Ray cluster instead (``"auto"``, ``"local"`` for a Ray instance on this machine, or
    ``ray://host:port``), where ``root`` must be storage that every node sees."""
    from explab.config import _deep_merge, build_config, parse_overrides

    steps = study.budget(budget)
    if jobs < 1:
        raise ConfigError(f"--jobs must be at least 1, got {jobs}")
    todo: list[tuple[Cell, dict[str, Any], Path]] = []
    for cell in study.cells(seeds, only):
        data = _deep_merge(study.config_dict(cell, steps, root), parse_overrides(list(overrides)))
        if jobs > 1 or ray_address is not None:
            data.setdefault("env", {})["vectorization"] = "sync"
        build_config(data)  # a bad override fails here, before anything trains
        run_dir = study.run_dir(cell, root)
        done = cell_status(run_dir)
        if done is not None and done > steps - _update_size(run_dir):
            log(f"  done     {cell.key} seed {cell.seed} ({done:,} steps)")
            continue
        log(f"  {'resume' if done else 'start':8s} {cell.key} seed {cell.seed} "
            f"({done or 0:,} -> {steps:,} steps)  {run_dir}")
        todo.append((cell, data, run_dir))
    if dry_run or not todo:
        return []
    if ray_address is not None:
        return _sweep_ray(todo, ray_address, log)
    if jobs == 1:
        return [_run_cell(data, str(run_dir), 2) for _, data, run_dir in todo]
    ctx = mp.get_context("spawn")
    slots, stop = ctx.Value("i", 0), ctx.Event()
    with ctx.Pool(jobs, initializer=_init_worker, initargs=(slots, stop)) as pool:
        pending = [pool.apply_async(_run_pooled, (data, str(run_dir))) for _, data, run_dir in todo]
        results = []
        for job in pending:
            while True:
                try:
                    results.append(job.get())
                    break
                except KeyboardInterrupt:
                    # Ctrl-C reaches the workers too: each running run finishes its update and
                    # saves a checkpoint; the ones not started return at once. Wait for them.
                    stop.set()
                    log("stopping: each running run saves a checkpoint; `explab sweep` again resumes them")
        pool.close()
        pool.join()
    stopped = [r for r in results if r.get("stopped")]
    if stopped:
        raise KeyboardInterrupt(f"sweep stopped; {len(stopped)} runs to resume")
    return results


def _init_worker(slots: Any, stop: Any) -> None:
    """Pin this pool worker, and every process it starts (env workers, a game's engine), to a
    core of its own, round robin: runs side by side then never share a core, and a process
    never waits for one it woke on the other core (costly on a VM; see vizdoom.pin_cores)."""
    import os

    global _STOP
    _STOP = stop
    with slots.get_lock():
        slot = slots.value
        slots.value += 1
    if hasattr(os, "sched_getaffinity"):
        cores = sorted(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {cores[slot % len(cores)]})


def _sweep_ray(todo: list[tuple[Cell, dict[str, Any], Path]], address: str,
               log: Callable[[str], None]) -> list[dict[str, Any]]:
    try:
        import ray
    except ImportError:
        raise ExplabError("--ray needs Ray: pip install 'explab[cluster]'") from None
    try:
        ray.init(address=None if address == "local" else address, include_dashboard=False,
                 log_to_driver=False, ignore_reinit_error=True)
    except (ConnectionError, RuntimeError, ValueError) as err:
        raise ExplabError(f"--ray {address}: no Ray cluster could be reached ({err}). Start one "
                          "(`ray start --head` on the head node), or pass --ray local for a Ray "
                          "instance on this machine") from None
    try:
        remote = ray.remote(num_cpus=1)(_run_cell)
        refs = [remote.remote(data, str(run_dir.resolve()), 1) for _, data, run_dir in todo]
        log(f"sent {len(refs)} runs to the Ray cluster")
        return list(ray.get(refs))
    finally:
        ray.shutdown()
