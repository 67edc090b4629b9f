"""The ``explab`` command: train, eval, render, plot, list, demo."""

from __future__ import annotations

import argparse
import os
import shlex
import sys
import textwrap
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from explab.core.stopping import exit_code, interrupting, stop_reason
from explab.errors import ExplabError

if TYPE_CHECKING:
    from explab.config import Config

#: where `explab sweep` puts its runs and `explab report` reads them
STUDY_ROOT = "runs/studies"
#: `explab eval` and `explab render`: which checkpoint of a run directory to load
CHECKPOINT_CHOICE = {"choices": ["latest", "best"], "default": "latest",
                     "help": "latest (where training stopped) or best (the best evaluation so far)"}


#: the range of each numeric option, as config keys have theirs (config.check_range):
#: dest -> (low, high, low_open, what the value means)
OPTION_RANGES: dict[str, tuple[float, float | None, bool, str]] = {
    "episodes": (1, None, False, "episodes to run"),
    "fps": (1, None, False, "frames per second of the video"),
    "max_steps": (1, None, False, "steps an episode may take"),
    "seed": (0, 2**32 - 1, False, "numpy seeds take 32 bits"),
    "seeds": (1, None, False, "the study's first N seeds"),
    "jobs": (1, None, False, "runs side by side"),
    "progress_every": (0, None, False, "0: a line only as runs end"),
    "budget_scale": (0, None, True, "e.g. 0.1 for a quick version"),
    "window": (1, None, False, "episodes in the success ratio"),
}


def check_options(args: argparse.Namespace) -> None:
    """One ConfigError naming the first numeric option out of its range (or not finite),
    before a command starts: a count of 0 would otherwise fail deep inside, as a traceback."""
    import math

    from explab.config import check_range
    from explab.errors import ConfigError

    for dest, (low, high, low_open, hint) in OPTION_RANGES.items():
        value = getattr(args, dest, None)
        if value is None:
            continue
        option = "--" + dest.replace("_", "-")
        if any(math.isinf(v) for v in (value if isinstance(value, list) else [value])):
            raise ConfigError(f"option '{option}' must be a finite number, got {value} ({hint})")
        check_range({option: value}, low, high, low_open=low_open, hint=hint, kind="option")


def _resolved_config(args: argparse.Namespace, command: str) -> Config:
    """The config ``args.source`` (a preset, a YAML file, or the first override), the
    overrides and ``--import`` give, built and checked as a run would get it."""
    from explab.config import build_config
    from explab.experiments.presets import get_preset

    overrides = list(args.overrides)
    preset, file = None, None
    if args.source is not None:
        if "=" in args.source:
            overrides.insert(0, args.source)
        elif args.source.endswith((".yaml", ".yml")) or Path(args.source).is_file():
            file = args.source
        else:
            preset = get_preset(args.source)
    elif command == "train" and not overrides:
        raise ExplabError("explab train needs a preset (`explab list presets`), a YAML file or key=value "
                          "overrides; `explab train env.id=minigrid:MiniGrid-DoorKey-5x5-v0` trains the "
                          "defaults (`explab config --keys` lists them)")
    return build_config(preset, file, overrides, imports=args.imports)


def _cmd_train(args: argparse.Namespace) -> None:
    from explab.config import config_yaml
    from explab.training import Trainer
    from explab.training.run_dir import resume_config

    if args.resume:
        overrides = list(args.overrides)
        if args.source is not None:
            if "=" not in args.source:
                raise ExplabError("--resume takes the run directory and key=value overrides only; "
                                  "its saved config.yaml is used")
            overrides.insert(0, args.source)
        cfg = resume_config(args.resume, overrides)
        if args.print_config:
            print(config_yaml(cfg), end="")
            return
        trainer = Trainer(cfg, run_dir=args.resume, resume=True)
    else:
        cfg = _resolved_config(args, "train")
        if args.print_config:
            print(config_yaml(cfg), end="")
            return
        if args.source is None or "=" in args.source:
            print(f"no preset or config file: explab's defaults with your overrides ({cfg.algo} on "
                  f"{cfg.env.id}; `explab config` prints them all)")
        trainer = Trainer(cfg, run_dir=args.run_dir)
    print(f"run directory: {trainer.run_dir}")
    try:
        result = trainer.train()
    except KeyboardInterrupt as stop:  # Ctrl-C, SIGTERM or SIGHUP (core/stopping.py)
        saved = "checkpoint saved" if getattr(stop, "saved", False) else "before a checkpoint"
        print(f"\n{stop_reason(stop)}; {saved}. Resume with: explab train --resume {trainer.run_dir}")
        sys.exit(exit_code(stop))
    finally:
        trainer.close()
    if result:
        print("final evaluation: " + ", ".join(f"{k}={v:.3f}" for k, v in result.items()))


def _cmd_config(args: argparse.Namespace) -> None:
    """The config keys (``--keys``), or the resolved config of a preset, file and overrides."""
    from explab.config import config_yaml, describe_keys
    from explab.registry import load_components

    load_components(args.imports or [])
    if args.keys is not None:
        if args.source is not None or args.overrides:
            raise ExplabError("explab config --keys [SECTION] lists the keys and their defaults; "
                              "without --keys it prints a preset's or file's resolved config")
        print(describe_keys(args.keys or None))
        return
    print(config_yaml(_resolved_config(args, "config")), end="")


def _cmd_eval(args: argparse.Namespace) -> None:
    from explab.training.loading import evaluate_checkpoint

    result = evaluate_checkpoint(args.path, episodes=args.episodes, deterministic=args.deterministic,
                                 which=args.checkpoint)
    for key, value in result.items():
        print(f"{key}: {value:.4f}")


def _cmd_plot(args: argparse.Namespace) -> None:
    from explab.analysis import plot_curves, plot_heatmaps

    runs = [Path(p) for p in args.runs]
    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    metric = args.metric
    name = metric.replace("/", "_")
    path = plot_curves(runs, out_dir / f"curves_{name}.png", metric=metric)
    print(f"learning curves: {path}")
    if args.heatmaps:
        for p in plot_heatmaps(runs, out_dir):
            print(f"first-visit heatmap: {p}")


def _cmd_list(args: argparse.Namespace) -> None:
    from explab.envs import list_env_ids
    from explab.experiments.presets import DESCRIPTIONS
    from explab.registry import LEARNERS, METHODS, SUITES, load_components

    load_components(args.imports or [])
    what = _LIST_ALIASES.get(args.what, args.what)
    if what in ("all", "envs"):
        for name, suite in SUITES.items():
            print(f"environments of suite '{name}' ({suite.description}), prefixed {name}:")
            blocked: dict[str, list[str]] = {}
            for env_id in list_env_ids(name):
                reason = suite().unavailable(env_id.split(":", 1)[1])
                if reason is None:
                    print(f"  {env_id}")
                else:
                    blocked.setdefault(reason, []).append(env_id)
            for reason, env_ids in blocked.items():
                print(f"  not trainable ({reason}):")
                print(textwrap.fill(", ".join(env_ids), 100, initial_indent="    ", subsequent_indent="    "))
            for note in suite().list_notes():
                print(f"  ({note})")
    if what in ("all", "algos"):
        print("algorithms (algo=):")
        for name, cls in LEARNERS.items():
            print(f"  {name:10s} {cls.description}")
    if what in ("all", "intrinsic"):
        print("intrinsic methods (intrinsic.method=): none (no bonus)")
        for name, cls in METHODS.items():
            print(f"  {name:10s} {cls.description}")
    if what in ("all", "presets"):
        print("presets:")
        for name, text in DESCRIPTIONS.items():
            print(f"  {name:30s} {text}")
    if what in ("all", "studies"):
        print("studies (explab sweep NAME, then explab report NAME; --ray needs "
              "`pip install 'explab[cluster]'`):")
        print(_study_lines())


#: words `explab list` takes for its sections
_LIST_ALIASES = {"algorithms": "algos", "learners": "algos", "methods": "intrinsic", "bonuses": "intrinsic"}


def _study_lines() -> str:
    """One line per shipped study: its name, title, paper, runs and budgets."""
    import explab.experiments  # noqa: F401  (registers the shipped studies)
    from explab.study.model import studies

    lines = []
    for name, make in studies().items():
        study = make()
        budgets = ", ".join(f"{k} {v:,}" for k, v in study.budgets.items())
        lines.append(f"  {name:26s} {study.title} [{study.paper}]; {len(study.cells())} runs; budgets: {budgets} steps")
    return "\n".join(lines)


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose epilog may be a function, run only when help is shown (the
    studies' list imports them all)."""

    def __init__(self, *args: object, epilog_fn: Callable[[], str] | None = None, **kwargs: object) -> None:
        super().__init__(*args, **kwargs)  # type: ignore[arg-type]
        self.epilog_fn = epilog_fn

    def format_help(self) -> str:
        if self.epilog_fn is not None:
            self.epilog = self.epilog_fn()
        return super().format_help()


def _cmd_sweep(args: argparse.Namespace) -> None:
    from explab.errors import ConfigError
    from explab.experiments import get_study
    from explab.experiments.sweep import sweep

    study = get_study(args.study)
    if args.seeds is not None and args.seed:
        raise ConfigError("give --seeds N (the study's first N seeds) or --seed S ..., not both")
    seeds = args.seed or (study.seed_list(args.seeds) if args.seeds is not None else None)
    cells = study.cells(seeds, args.only or ())  # an unknown cell fails before the header
    steps = sorted({study.budget(args.budget, c.group, args.budget_scale) for c in cells})
    per_run = " or ".join(f"{s:,}" for s in steps)
    print(f"study {study.name}: {study.title}; {per_run} steps per run, under {args.root}/{study.name}")
    try:
        results = sweep(study, args.budget, seeds=seeds, only=args.only or (), root=args.root, jobs=args.jobs,
                        ray_address=args.ray, overrides=args.overrides, dry_run=args.dry_run,
                        budget_scale=args.budget_scale, progress_every=args.progress_every,
                        archive=args.archive)
    except KeyboardInterrupt as stop:
        # a bare KeyboardInterrupt (one run in this process) has no message of its own
        print(f"\n{str(stop) or 'sweep stopped'}: the same command resumes them from their checkpoints")
        sys.exit(exit_code(stop))
    if results:
        print(f"{len(results)} runs trained; `{_report_command(args)}` writes the page")


def _report_command(args: argparse.Namespace) -> str:
    """The report of the sweep just run: the budget, scale, root and archive it used, so the
    page reads the same runs."""
    parts = ["explab", "report", args.study, "--budget", str(args.budget)]
    if args.budget_scale != 1.0:
        parts += ["--budget-scale", f"{args.budget_scale:g}"]
    if args.root != STUDY_ROOT:
        parts += ["--root", str(args.root)]
    if args.archive:
        parts += ["--archive", str(args.archive)]
    return shlex.join(parts)  # a path with a space still pastes as one argument


def _cmd_report(args: argparse.Namespace) -> None:
    from explab.analysis.report import write_report
    from explab.experiments import get_study

    study = get_study(args.study)
    out = write_report(study, root=args.root, out=args.out, budget=args.budget,
                       budget_scale=args.budget_scale, window=args.window, archive=args.archive)
    print(f"wrote {out}")


def _cmd_demo(args: argparse.Namespace) -> None:
    from explab.demo import run_demo

    run_demo(run_root=args.run_root, out_dir=Path(args.out), overrides=args.overrides, fresh=args.fresh)


def _cmd_render(args: argparse.Namespace) -> None:
    from explab.training.loading import render_episodes

    out = render_episodes(args.path, args.out, episodes=args.episodes, deterministic=args.deterministic,
                          fps=args.fps, max_steps=args.max_steps, seed=args.seed, which=args.checkpoint)
    print(f"{args.out}: {int(out['frames'])} frames, mean return {out['return']:.3f}")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="explab", description="Curiosity-driven exploration experiments.")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("train", help="train from a preset or YAML config, with key=value overrides")
    p.add_argument("source", nargs="?", help="preset name (see `explab list presets`) or a YAML file")
    p.add_argument("overrides", nargs="*", help="key=value, e.g. ppo.lr=3e-4 env.num_envs=16")
    p.add_argument("--run-dir", help="where to write the run (default runs/<name>/seed_<seed>)")
    p.add_argument("--resume", metavar="RUN_DIR",
                   help="continue an interrupted run, or extend a finished one with total_steps=")
    p.add_argument("--import", dest="imports", action="append", metavar="MODULE",
                   help="a module or .py file that registers a suite, learner or bonus of your own")
    p.add_argument("--print-config", action="store_true",
                   help="print the resolved config (as config.yaml would hold it) and exit without training")
    p.set_defaults(func=_cmd_train)

    p = sub.add_parser("config", help="the resolved config of a preset or file, or every key with its default",
                       description="explab config [PRESET|FILE.yaml] [key=value ...] prints the resolved "
                                   "config without training; explab config --keys [SECTION] lists every "
                                   "key (or a section's: ppo, env, intrinsic.rnd, top) with its type, "
                                   "default and meaning.")
    p.add_argument("source", nargs="?", help="preset name (see `explab list presets`) or a YAML file")
    p.add_argument("overrides", nargs="*", help="key=value, e.g. ppo.lr=3e-4")
    p.add_argument("--keys", nargs="?", const="", metavar="SECTION",
                   help="list the keys, their types, defaults and meanings (all, or one section's)")
    p.add_argument("--import", dest="imports", action="append", metavar="MODULE",
                   help="a module or .py file whose components' keys to include")
    p.set_defaults(func=_cmd_config)

    p = sub.add_parser("eval", help="evaluate a run directory or checkpoint")
    p.add_argument("path")
    p.add_argument("--episodes", type=int, default=50)
    p.add_argument("--deterministic", action="store_true", help="greedy actions")
    p.add_argument("--checkpoint", **CHECKPOINT_CHOICE)
    p.set_defaults(func=_cmd_eval)

    p = sub.add_parser("plot", help="learning curves (mean ± std over seeds) and heatmaps")
    p.add_argument("runs", nargs="+", help="run directories, or folders of seed_* runs")
    p.add_argument("--metric", default="eval/return")
    p.add_argument("--out", default="plots")
    p.add_argument("--heatmaps", action="store_true", help="also draw first-visit heatmaps")
    p.set_defaults(func=_cmd_plot)

    p = sub.add_parser("list", help="environments, algorithms, intrinsic methods, presets")
    p.add_argument("what", nargs="?", default="all",
                   choices=["all", "envs", "algos", "intrinsic", "presets", "studies", *_LIST_ALIASES])
    p.add_argument("--import", dest="imports", action="append", metavar="MODULE")
    p.set_defaults(func=_cmd_list)

    p = sub.add_parser("render", help="record episodes of a trained policy as a GIF or MP4")
    p.add_argument("path", help="a run directory or checkpoint")
    p.add_argument("--out", required=True, help="FILE.gif or FILE.mp4")
    p.add_argument("--episodes", type=int, default=1)
    p.add_argument("--deterministic", action="store_true", help="greedy actions")
    p.add_argument("--fps", type=int, default=15)
    p.add_argument("--max-steps", type=int, default=2_000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--checkpoint", **CHECKPOINT_CHOICE)
    p.set_defaults(func=_cmd_render)

    p = sub.add_parser("sweep", help="run a study's grid of runs (resumable; locally or on Ray)",
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       epilog_fn=lambda: "studies:\n" + _study_lines())
    p.add_argument("study", help="see `explab list studies`")
    p.add_argument("overrides", nargs="*", help="key=value for every run, e.g. env.num_envs=8")
    p.add_argument("--budget", default="reduced", help="a budget of the study (`explab list studies`) or a number of steps per run")
    p.add_argument("--budget-scale", type=float, default=1.0, metavar="F",
                   help="run F times the budget, e.g. 0.1 for a quick version")
    p.add_argument("--seeds", type=int, metavar="N", help="the study's first N seeds (default: all of them)")
    p.add_argument("--seed", type=int, nargs="+", metavar="S", help="these seeds")
    p.add_argument("--progress-every", type=float, default=300.0, metavar="SECONDS",
                   help="how often a line says what is done and the time left (0: only as runs end)")
    p.add_argument("--only", nargs="+", metavar="GROUP[/METHOD]",
                   help="cells to run, e.g. very_sparse/sgem sparse '*/rnd'")
    p.add_argument("--root", default=STUDY_ROOT, help="where the runs go")
    p.add_argument("--jobs", type=int, default=1, help="runs side by side on this machine")
    p.add_argument("--ray", metavar="ADDRESS", help="send the runs to a Ray cluster (auto, local, ray://...)")
    p.add_argument("--dry-run", action="store_true", help="list what would run")
    p.add_argument("--archive", metavar="DIR", help="skip the cells DIR holds; archive each finished run there, small enough to commit")
    p.set_defaults(func=_cmd_sweep)

    p = sub.add_parser("report", help="a study's results page (table, speed-ups, figures)")
    p.add_argument("study")
    p.add_argument("--budget", default="reduced", help="the step to read the table at: a budget's name or a number")
    p.add_argument("--budget-scale", type=float, default=1.0, metavar="F", help="as the sweep's")
    p.add_argument("--root", default=STUDY_ROOT)
    p.add_argument("--out", help="the markdown file (default <root>/<study>/report.md)")
    p.add_argument("--window", type=int, default=100, help="episodes in the success ratio")
    p.add_argument("--archive", metavar="DIR", help="archived runs (explab sweep --archive) to read beside --root")
    p.set_defaults(func=_cmd_report)

    p = sub.add_parser("demo", help="train PPO and PPO + RND on a sparse-reward task and plot them")
    p.add_argument("--run-root", default="runs/demo")
    p.add_argument("--out", default="runs/demo/plots")
    p.add_argument("--fresh", action="store_true", help="delete this invocation's earlier runs first")
    p.add_argument("overrides", nargs="*", help="key=value for both runs, e.g. total_steps=100000")
    p.set_defaults(func=_cmd_demo)
    return parser


def main(argv: list[str] | None = None) -> None:
    parser = build_parser()
    args, extra = parser.parse_known_args(argv)
    # key=value overrides may come after options too (`explab sweep S --jobs 2 a2c.lr=1e-3`)
    if extra and hasattr(args, "overrides") and all("=" in e and not e.startswith("-") for e in extra):
        args.overrides = [*(args.overrides or []), *extra]
    elif extra:
        parser.error(f"unrecognized arguments: {' '.join(extra)}")
    try:
        check_options(args)
        with interrupting():  # SIGTERM and SIGHUP stop a command as Ctrl-C does
            args.func(args)
            sys.stdout.flush()  # a closed pipe shows here, where it is caught, not at exit
    except BrokenPipeError:
        if not _stdout_closed():
            raise  # a pipe to a worker process: a real fault
        # `explab list | head`: the reader has all it wanted. Python's docs (signal, "Note on
        # SIGPIPE"): point stdout at devnull, so the flush at exit does not raise again.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        sys.exit(1)
    except ExplabError as err:
        print(f"explab: error: {err}", file=sys.stderr)
        sys.exit(2)
    except KeyboardInterrupt as stop:  # before a command could save anything
        print(f"\nexplab: {stop_reason(stop)}", file=sys.stderr)
        sys.exit(exit_code(stop))


def _stdout_closed() -> bool:
    """Whether stdout is a pipe whose reader has gone (poll's POLLERR); True where poll is
    missing (Windows), as a BrokenPipeError is then most likely stdout's."""
    import select

    if not hasattr(select, "poll"):
        return True
    poller = select.poll()
    try:
        poller.register(sys.stdout.fileno(), select.POLLOUT)
    except (OSError, ValueError):  # no real file behind stdout
        return False
    return any(events & select.POLLERR for _, events in poller.poll(0))


if __name__ == "__main__":  # pragma: no cover
    main()
