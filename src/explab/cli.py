"""The ``explab`` command: train, eval, render, plot, list, demo."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from explab.errors import ExplabError


def _cmd_train(args: argparse.Namespace) -> None:
    from explab.config import build_config
    from explab.experiments.presets import get_preset
    from explab.training import Trainer
    from explab.training.trainer import resume_config

    if args.resume:
        overrides = list(args.overrides)
        if args.source is not None:
            if "=" not in args.source:
                raise ExplabError("--resume takes the run directory and key=value overrides only; "
                                  "its saved config.yaml is used")
            overrides.insert(0, args.source)
        cfg = resume_config(args.resume, overrides)
        trainer = Trainer(cfg, run_dir=args.resume, resume=True)
    else:
        overrides = list(args.overrides)
        if args.imports:
            from explab.registry import load_components

            load_components(args.imports)
            overrides.append(f"imports={list(args.imports)!r}")
        preset, file = None, None
        if args.source is not None:
            if "=" in args.source:
                overrides.insert(0, args.source)
            elif args.source.endswith((".yaml", ".yml")) or Path(args.source).is_file():
                file = args.source
            else:
                preset = get_preset(args.source)
        cfg = build_config(preset, file, overrides)
        trainer = Trainer(cfg, run_dir=args.run_dir)
    print(f"run directory: {trainer.run_dir}")
    try:
        result = trainer.train()
    except KeyboardInterrupt:
        print(f"\ninterrupted; checkpoint saved. Resume with: explab train --resume {trainer.run_dir}")
        sys.exit(130)
    finally:
        trainer.close()
    if result:
        print("final evaluation: " + ", ".join(f"{k}={v:.3f}" for k, v in result.items()))


def _cmd_eval(args: argparse.Namespace) -> None:
    from explab.training.loading import evaluate_checkpoint

    result = evaluate_checkpoint(args.path, episodes=args.episodes, deterministic=args.deterministic)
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
    from explab.config import Config
    from explab.envs import list_env_ids
    from explab.experiments.presets import DESCRIPTIONS
    from explab.registry import LEARNERS, METHODS, SUITES, load_components

    load_components(args.imports or [])
    what = args.what
    if what in ("all", "envs"):
        for name, suite in SUITES.items():
            print(f"environments of suite '{name}' ({suite.description}), prefixed {name}:")
            for env_id in list_env_ids(name):
                print(f"  {env_id}")
            if name != "minigrid":
                continue
            try:
                cfg = Config()
                cfg.minigrid.backend = "envpool"
                n = len(list_env_ids("minigrid", cfg))
                print(f"  ({n} MiniGrid ids also run on minigrid.backend=envpool, in C++, symbolic view)")
            except ExplabError:
                print("  (minigrid.backend=envpool needs `pip install 'explab[envpool]'`)")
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


def _cmd_demo(args: argparse.Namespace) -> None:
    from explab.experiments.demo import run_demo

    run_demo(run_root=args.run_root, out_dir=Path(args.out), overrides=args.overrides, fresh=args.fresh)


def _cmd_render(args: argparse.Namespace) -> None:
    from explab.training.loading import render_episodes

    out = render_episodes(args.path, args.out, episodes=args.episodes, deterministic=args.deterministic,
                          fps=args.fps, max_steps=args.max_steps, seed=args.seed)
    print(f"{args.out}: {int(out['frames'])} frames, mean return {out['return']:.3f}")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="explab", description="Curiosity-driven exploration experiments.")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("train", help="train from a preset or YAML config, with key=value overrides")
    p.add_argument("source", nargs="?", help="preset name (see `explab list presets`) or a YAML file")
    p.add_argument("overrides", nargs="*", help="key=value, e.g. ppo.lr=3e-4 env.num_envs=16")
    p.add_argument("--run-dir", help="where to write the run (default runs/<name>/seed_<seed>)")
    p.add_argument("--resume", metavar="RUN_DIR",
                   help="continue an interrupted run, or extend a finished one with total_steps=")
    p.add_argument("--import", dest="imports", action="append", metavar="MODULE",
                   help="a module or .py file that registers a suite, learner or bonus of your own")
    p.set_defaults(func=_cmd_train)

    p = sub.add_parser("eval", help="evaluate a run directory or checkpoint")
    p.add_argument("path")
    p.add_argument("--episodes", type=int, default=50)
    p.add_argument("--deterministic", action="store_true", help="greedy actions")
    p.set_defaults(func=_cmd_eval)

    p = sub.add_parser("plot", help="learning curves (mean ± std over seeds) and heatmaps")
    p.add_argument("runs", nargs="+", help="run directories, or folders of seed_* runs")
    p.add_argument("--metric", default="eval/return")
    p.add_argument("--out", default="plots")
    p.add_argument("--heatmaps", action="store_true", help="also draw first-visit heatmaps")
    p.set_defaults(func=_cmd_plot)

    p = sub.add_parser("list", help="environments, algorithms, intrinsic methods, presets")
    p.add_argument("what", nargs="?", default="all", choices=["all", "envs", "algos", "intrinsic", "presets"])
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
    p.set_defaults(func=_cmd_render)

    p = sub.add_parser("demo", help="train PPO and PPO + RND on a sparse-reward task and plot them")
    p.add_argument("--run-root", default="runs/demo")
    p.add_argument("--out", default="runs/demo/plots")
    p.add_argument("--fresh", action="store_true", help="delete this invocation's earlier runs first")
    p.add_argument("overrides", nargs="*", help="key=value for both runs, e.g. total_steps=100000")
    p.set_defaults(func=_cmd_demo)
    return parser


def main(argv: list[str] | None = None) -> None:
    args = build_parser().parse_args(argv)
    try:
        args.func(args)
    except ExplabError as err:
        print(f"explab: error: {err}", file=sys.stderr)
        sys.exit(2)


if __name__ == "__main__":  # pragma: no cover
    main()
