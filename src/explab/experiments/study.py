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
import math
import multiprocessing as mp
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from explab.errors import ConfigError, ExplabError
from explab.experiments.progress import live_progress, run_progress


@dataclass(frozen=True)
class Group:
    key: str
    label: str
    env_id: str
    #: named budgets of this group's runs where they differ from the study's (the thesis runs
    #: sequential rooms for 400k steps and the others for 800k)
    budgets: dict[str, int] = field(default_factory=dict, hash=False, compare=False)


@dataclass(frozen=True)
class Method:
    key: str
    label: str
    preset: dict[str, Any] = field(default_factory=dict, hash=False, compare=False)
    #: ``group/method``: each seed of this method starts from the weights of that cell's run
    #: of the same seed (pre-training), which the sweep runs first
    init_from: str | None = None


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
    #: "return" studies: the logged column the curves show; ``eval/...`` from eval.csv, any
    #: other (``icm/forward_loss``, ``train/collisions``) from metrics.csv; times ``scale``
    column: str = "eval/return"
    scale: float = 1.0
    ylabel: str | None = None
    #: > 0: a training column's mean over the last ``window`` episodes (the rows weighted by
    #: their episodes), not each row's own, which a short row bases on one or two episodes
    window: int = 0


@dataclass
class Milestone:
    """A "return" study's claim about when something first happens: the first evaluation
    (or training row) at which ``column`` reaches ``threshold``, per run."""

    label: str
    column: str
    threshold: float
    #: (group, method) -> the paper's words for it
    paper: dict[tuple[str, str], str] = field(default_factory=dict)
    #: the groups it is about (empty: every group with the column)
    groups: tuple[str, ...] = ()
    #: > 0: over the last ``window`` training episodes, as :attr:`Figure.window`
    window: int = 0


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
    #: (strings: a paper's words where it gives no number)
    anchors: dict[tuple[str, str], float | str] = field(default_factory=dict)
    #: other published numbers, as lines for the report
    notes: tuple[str, ...] = ()
    #: (method, baseline) pairs whose speed-up to a 100 % success ratio the report gives,
    #: with the paper's figure for each
    speedups: dict[tuple[str, str], float] = field(default_factory=dict)
    #: the group whose first-visit maps (the lowest seed of each method) the report shows,
    #: with each bonus's diagnostics (:mod:`explab.analysis.diagnostics`)
    heatmap_group: str | None = None
    #: fractions of the budget at which the diagnostics table reads each run
    diagnostic_steps: tuple[float, ...] = ()
    #: the steps the paper's numbers (``anchors``) are read at, where not the full budget
    #: (a pilot shorter than the paper's runs)
    paper_steps: int | None = None
    #: what the report reads: "success", the training success ratio (ViZDoom), or "return",
    #: the evaluation's mean extrinsic return (the thesis)
    metric: str = "success"
    #: "return" studies: groups whose first-visit maps are drawn per run rather than averaged
    per_run_maps: tuple[str, ...] = ()
    #: "return" studies: when each run first reached what the paper claims
    milestones: tuple[Milestone, ...] = ()
    #: whether the archive keeps a finished run's final checkpoint (trained agents for
    #: ``explab eval``). A run part-way always keeps its latest, to resume from. The lab3d
    #: studies' twenty 1M-step runs would add 5-18 MB each to the repository for agents no
    #: page reads, so they keep curves only
    final_checkpoint: bool = True
    #: "return" studies: (column, its heading) of the last evaluation shown per cell
    final_columns: tuple[tuple[str, str], ...] = ()

    def train_columns(self) -> tuple[str, ...]:
        """metrics.csv columns the report reads beyond the archive's own."""
        cols = [f.column for f in self.figures] + [m.column for m in self.milestones]
        return tuple(dict.fromkeys(c for c in cols if not c.startswith("eval/")))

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

    def budget(self, budget: str | int, group: Group | None = None, scale: float = 1.0) -> int:
        """Steps per run: a number, or a budget's name (the group's own where it has one),
        times ``scale`` (``--budget-scale`` for quick versions)."""
        if not (math.isfinite(scale) and scale > 0):
            raise ConfigError(f"--budget-scale must be a positive number, got {scale}")
        if isinstance(budget, int) or str(budget).isdigit():
            steps = int(budget)
            if steps <= 0:
                raise ConfigError(f"a study's budget must be a positive number of steps, got {steps}")
        elif group is not None and budget in group.budgets:
            steps = group.budgets[budget]
        elif budget in self.budgets:
            steps = self.budgets[budget]
        else:
            raise ConfigError(_unknown("budget", str(budget), list(self.budgets), self.name,
                                       extra=" or a number of steps"))
        return max(1, round(steps * scale))

    def seed_list(self, n: int | None = None) -> list[int]:
        """The study's first ``n`` seeds (all of them without ``n``), for ``--seeds N``."""
        if n is None:
            return list(self.seeds)
        if n < 1:
            raise ConfigError(f"--seeds must be at least 1, got {n}")
        if n <= len(self.seeds):
            return list(self.seeds[:n])
        return list(self.seeds) + [max(self.seeds) + 1 + i for i in range(n - len(self.seeds))]

    def config_dict(self, cell: Cell, steps: int, root: str | Path) -> dict[str, Any]:
        """The cell's config: the base, the method's fragment, then its env, seed and place."""
        from explab.config import deep_merge

        data = deep_merge(copy.deepcopy(self.base), copy.deepcopy(cell.method.preset))
        data.setdefault("env", {})["id"] = cell.group.env_id
        data.update(name=cell.method.key, seed=cell.seed, total_steps=steps,
                    run_root=str(Path(root) / self.name / cell.group.key))
        return data

    def source_cell(self, cell: Cell) -> Cell:
        """The cell whose run of the same seed ``cell`` warm-starts from."""
        group, _, method = str(cell.method.init_from).partition("/")
        return Cell(self.group(group), self.method(method), cell.seed)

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
    """The registered studies: the shipped ones (:mod:`explab.experiments.studies`, which
    importing :mod:`explab.experiments` registers) and any registered since."""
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


def reached(step: int | None, target: int) -> bool:
    """Whether a run that got to ``step`` is done at ``target`` steps: only at the target or
    past it. The trainer rounds its updates up, so a finished run is never short of it; one
    that is (an older run, rounded down) trains on to it."""
    return step is not None and step >= target


def under_way(last: int, update: int, target: int) -> bool:
    """Whether a run that has logged up to ``last``, in steps of ``update`` between log rows,
    is still short of ``target``: by a whole row or more. An older trainer rounded its updates
    down, so a run it finished can be up to one update short; that one is done, not under way."""
    return target - last >= max(update, 1)


def scaled_eval(data: dict[str, Any], scale: float) -> dict[str, Any]:
    """``data`` with its evaluation scaled as its budget is (``--budget-scale``), so that
    evaluation takes the same share of a quick version as of the full run: sqrt(scale) times
    as many evaluation points (``eval.every_steps`` times sqrt(scale) over scale times the
    steps), each of sqrt(scale) times the episodes (at least one; ``eval.num_envs`` no more
    than those). Scaling the cadence alone kept every evaluation of the full run: at 0.05,
    rnd-sequential-rooms' Random and DQN cells evaluated 15 times the steps they trained."""
    from explab.config import EvalConfig

    if scale == 1.0:
        return data
    ev = data.setdefault("eval", {})
    factor = math.sqrt(scale)
    every = int(ev.get("every_steps", EvalConfig.every_steps))
    if every > 0:
        ev["every_steps"] = max(1, round(every * factor))
    episodes = int(ev.get("episodes", EvalConfig.episodes))
    if episodes > 0:
        ev["episodes"] = max(1, round(episodes * factor))
        ev["num_envs"] = min(int(ev.get("num_envs", EvalConfig.num_envs)), ev["episodes"])
    return data


def config_changes(run_dir: Path, data: dict[str, Any]) -> list[str]:
    """The keys whose value in the run's saved config differs from ``data``'s, leaving out the
    ones a resume may change, when checkpoints are written and where the run lives. A sweep
    that skipped or resumed such a run would report numbers from settings the study no
    longer has."""
    from explab.config import RESUME_KEYS, Config, build_config, flatten, load_yaml

    try:
        saved = flatten(Config.from_dict(load_yaml(run_dir / "config.yaml")).to_dict())
    except (OSError, ExplabError) as err:
        raise ConfigError(f"{run_dir}: its config.yaml cannot be read ({err}). Delete the run "
                          "directory to run it again") from None
    wanted = flatten(build_config(data).to_dict())
    # when checkpoints are kept and evaluations run (on envs and an RNG of their own), and
    # how many episodes on how many envs, change nothing a run trains, and a resume keeps its
    # own: a quick sweep (--budget-scale, its evaluations scaled) extends to the full one
    ignored = {*RESUME_KEYS, "run_root", "init_from", "checkpoint_every_steps", "keep_checkpoints",
               "eval.every_steps", "eval.episodes", "eval.num_envs"}
    return sorted(k for k in saved.keys() | wanted.keys()
                  if k not in ignored and saved.get(k) != wanted.get(k))


def _changed(run_dir: Path, data: dict[str, Any]) -> str | None:
    """One line for a run made with other settings than the study's, else None."""
    changes = config_changes(run_dir, data)
    if not changes:
        return None
    shown = ", ".join(changes[:6]) + (f" and {len(changes) - 6} more" if len(changes) > 6 else "")
    return f"{run_dir} was made with other settings than the study now has ({shown})"


def _run_cell(data: dict[str, Any], run_dir: str, torch_threads: int,
              keep: _Keep | None = None) -> dict[str, Any]:
    """Train one cell to ``data['total_steps']``: start it, or resume and extend it. With
    ``keep`` (:func:`_keep`), the run's progress is archived at each checkpoint."""
    from explab.config import build_config
    from explab.training.trainer import Trainer, resume_config

    path = Path(run_dir)
    resume = (path / "checkpoints" / "latest.pt").is_file()
    if resume:
        # how the cell runs now, typed by the config (a command-line `overlap=false` is the
        # string 'false' in ``data``), replaces how it ran before: these settings change the
        # speed, not what is learnt
        now = build_config(data)
        cfg = resume_config(path, [f"total_steps={data['total_steps']}", "progress=false",
                                   f"torch_threads={torch_threads}",
                                   f"env.vectorization={now.env.vectorization}",
                                   f"overlap={str(now.overlap).lower()}"])
    else:
        from explab.core.runlock import refuse_if_locked

        refuse_if_locked(path)  # never clear a run that another process is training
        if (path / "config.yaml").is_file():  # started, killed before its first checkpoint
            import shutil

            shutil.rmtree(path)
        cfg = build_config(data, overrides=["progress=false", f"torch_threads={torch_threads}"])
    trainer = Trainer(cfg, run_dir=path, resume=resume)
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


#: times Ray sends a run again after its worker died
RAY_RETRIES = 3

#: set in a pool worker: when it is set, runs not yet started return at once
_STOP: Any = None
#: whether this pool worker is in a run (Ctrl-C then interrupts it; between runs it only stops)
_RUNNING = False


def _run_pooled(data: dict[str, Any], run_dir: str, keep: _Keep | None = None) -> dict[str, Any]:
    global _RUNNING
    if _STOP is not None and _STOP.is_set():
        return {"run_dir": run_dir, "step": cell_status(Path(run_dir)) or 0, "stopped": True}
    _RUNNING = True
    try:
        return _run_cell(data, run_dir, 1, keep)
    except KeyboardInterrupt:  # before its training loop took Ctrl-C over: nothing to save
        _STOP.set()
        return {"run_dir": run_dir, "step": cell_status(Path(run_dir)) or 0, "stopped": True}
    finally:
        _RUNNING = False


Job = tuple[Cell, dict[str, Any], Path]


@dataclass(frozen=True)
class _Keep:
    """Where and how one cell's run is archived (picklable, for a pool worker)."""

    dest: Path
    max_rows: int | None
    columns: tuple[str, ...]
    final_checkpoint: bool = True

    def finished(self, run_dir: Path, step: int) -> None:
        from explab.experiments.archive import archive_run

        archive_run(run_dir, self.dest, step, max_rows=self.max_rows, columns=self.columns,
                    checkpoint=self.final_checkpoint)

    def progress(self, run_dir: Path, step: int) -> None:
        from explab.experiments.archive import archive_progress

        archive_progress(run_dir, self.dest, step, max_rows=self.max_rows, columns=self.columns)


def _keep(study: Study, cell: Cell, archive: str | Path | None) -> _Keep | None:
    if archive is None:
        return None
    return _Keep(study.run_dir(cell, archive), 500 if study.metric == "return" else None,
                 tuple(study.train_columns()), study.final_checkpoint)


def _sequential_threads(data: dict[str, Any]) -> int:
    """Torch threads for a run of ``--jobs 1``: every core, or the ``torch_threads=N`` the user
    gave. The override matters when something else shares the machine: with more OpenMP
    threads than free cores, the thesis CNN's convolutions ran 50x slower (5,000 -> 100
    steps/s) beside one other busy process on this 2-core machine. An overlap run's learner
    has one core (its collector and env workers have the rest): one thread, unless given
    (two trained SGEM at 695 steps/s against 966 with one)."""
    from explab.config import build_config
    from explab.envs import usable_cores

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
    finishes (:mod:`explab.experiments.archive`); a Ray run, whose node may not see it, only
    when it finishes."""
    from explab.config import build_config, deep_merge, parse_overrides
    from explab.experiments.archive import archived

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
            if mark is not None and (line := _changed(kept, data)) is not None:
                stale.append(line)
                continue
            if mark is not None and reached(mark["step"], steps):
                log(f"  done     {cell.key} seed {cell.seed} ({mark['step']:,} steps, archived in {archive})")
                continue
        done, listed = cell_status(run_dir), False
        if archive is not None and mark is not None and mark["step"] > (done or 0):
            from explab.core.runlock import refuse_if_locked
            from explab.experiments.archive import restore_run

            if dry_run:  # lists, touches nothing
                if mark.get("checkpoint"):
                    log(f"  would restore {cell.key} seed {cell.seed} from {archive} ({mark['step']:,} steps)")
                    done, listed = mark["step"], True  # the real sweep resumes from there
            else:
                refuse_if_locked(run_dir)  # never replace a run that another process is training
                if (back := restore_run(kept, run_dir)) is not None:  # a fresh machine: go on from it
                    log(f"  restored {cell.key} seed {cell.seed} from {archive} ({back:,} steps)")
                    done = back
        if done and not listed and (line := _changed(run_dir, data)) is not None:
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
    watch = _Progress(targets, log, progress_every)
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
                results += _sweep_ray(wave, ray_address, log, finished)
            elif jobs == 1:
                for cell, data, run_dir in wave:
                    results.append(_run_cell(data, str(run_dir), _sequential_threads(data),
                                             _keep(study, cell, archive)))
                    finished(results[-1])
            else:
                results += _sweep_pool(wave, jobs, log, finished,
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


#: times the local pool is started again after one of its workers died (killed, out of memory)
POOL_RETRIES = 3


def _sweep_pool(todo: list[Job], jobs: int, log: Callable[[str], None],
                finished: Callable[[dict[str, Any]], None],
                keeps: Sequence[_Keep | None] | None = None) -> list[dict[str, Any]]:
    """The runs on a pool of ``jobs`` processes. A worker that dies breaks the pool (the
    other workers are stopped too): the runs not finished are sent to a new pool and resume
    from their last checkpoints, so a killed run loses only the steps since its last one."""
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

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


class _Progress:
    """Done / running / left and the time left, from each run's own log: the steps the sweep
    has trained so far, over the time it has taken, against the steps still to train."""

    def __init__(self, targets: dict[Path, int], log: Callable[[str], None], every: float) -> None:
        self.targets, self.log = targets, log
        self.start = {d: run_progress(d) for d in targets}
        self.t0 = time.monotonic()
        self.locks = {d: _lock_mark(d) for d in targets}
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        if every > 0:
            self._thread = threading.Thread(target=self._loop, args=(every,), daemon=True)
            self._thread.start()

    def _loop(self, every: float) -> None:
        while not self._stop.wait(every):
            self.report()

    def line(self) -> str:
        done = running = left = 0
        trained = remaining = 0
        for d, target in self.targets.items():
            at = min(live_progress(d), target)
            trained += max(0, at - self.start[d])
            remaining += target - at
            if reached(cell_status(d), target):
                done += 1
            elif at > self.start[d] or self._taken(d):
                running += 1
            else:
                left += 1
        elapsed = time.monotonic() - self.t0
        eta = "unknown yet"
        if trained > 0 and elapsed > 0:
            eta = _duration(remaining * elapsed / trained)
        return (f"sweep: {done} done, {running} running, {left} left of {len(self.targets)} runs; "
                f"{trained:,} steps in {_duration(elapsed)}, about {eta} to go")

    def _taken(self, run_dir: Path) -> bool:
        """Whether a trainer took the run's lock since the sweep began: a run in its warm-up
        (EC's R-network pre-training) runs for minutes before its first logged row. The lock
        file is compared with how it was, not the lock probed, so a trainer taking it is never
        refused; the sweep's own checks before it began (a restore) do not count."""
        mark = _lock_mark(run_dir)
        return mark is not None and mark != self.locks[run_dir]

    def report(self) -> None:
        self.log(self.line())

    def close(self) -> None:
        self._stop.set()


def _lock_mark(run_dir: Path) -> tuple[int, str] | None:
    """The run's lock file as it is now (its time and who it names), None where it has none:
    each acquisition rewrites it."""
    from explab.core.runlock import LOCK_NAME

    path = run_dir / LOCK_NAME
    try:
        return path.stat().st_mtime_ns, path.read_text()
    except OSError:
        return None


def _duration(seconds: float) -> str:
    seconds = int(seconds)
    if seconds >= 3600:
        return f"{seconds // 3600}h{seconds % 3600 // 60:02d}m"
    if seconds >= 60:
        return f"{seconds // 60}m{seconds % 60:02d}s"
    return f"{seconds}s"


def _init_worker(slots: Any, stop: Any) -> None:
    """Pin this pool worker, and every process it starts (env workers, a game's engine), to a
    core of its own, round robin: runs side by side then never share a core, and a process
    never waits for one it woke on the other core (costly on a VM; see vizdoom.pin_cores)."""
    import os
    import signal

    global _STOP
    _STOP = stop

    def on_sigint(signum: int, frame: Any) -> None:
        stop.set()
        if _RUNNING:  # a run's training loop installs its own handler; this is before it
            raise KeyboardInterrupt

    from explab.core.stopping import guard_pool_worker

    # a terminal's SIGHUP as Ctrl-C; `stop` set by the parent (a SIGTERM), or its death, too
    for signum in guard_pool_worker(stop, lambda: _RUNNING):
        signal.signal(signum, on_sigint)
    with slots.get_lock():
        slot = slots.value
        slots.value += 1
    if hasattr(os, "sched_getaffinity"):
        cores = sorted(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {cores[slot % len(cores)]})


def _sweep_ray(todo: list[Job], address: str, log: Callable[[str], None],
               finished: Callable[[dict[str, Any]], None] | None = None) -> list[dict[str, Any]]:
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
        # A worker that dies (a node lost, a process killed) has its run sent again, up to
        # RAY_RETRIES times; the new attempt resumes from the run's last checkpoint.
        remote = ray.remote(num_cpus=1, max_retries=RAY_RETRIES)(_run_cell)
        refs = [remote.remote(data, str(run_dir.resolve()), 1) for _, data, run_dir in todo]
        log(f"sent {len(refs)} runs to the Ray cluster")
        out: dict[Any, dict[str, Any]] = {}
        waiting = list(refs)
        while waiting:
            ready, waiting = ray.wait(waiting, num_returns=1)
            out[ready[0]] = ray.get(ready[0])
            if finished is not None:
                finished(out[ready[0]])
        return [out[r] for r in refs]
    finally:
        ray.shutdown()
