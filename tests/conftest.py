"""Shared helpers: tiny, fast configs for trainer-level tests."""

from __future__ import annotations

import pytest
import torch

torch.set_num_threads(1)


def logged_column(base: list[str], root, name: str, *extra: str, preset: str | None = None,
                  log: str = "eval.csv", column: str = "eval/return") -> list[float]:
    """Train a run (a preset, then ``base`` and ``extra``) under ``root``; one column of one of
    its logs, in order, rows without it left out (the learning tests' measure)."""
    import csv

    from explab.config import build_config
    from explab.experiments.presets import get_preset
    from explab.training import Trainer

    cfg = build_config(get_preset(preset) if preset else None,
                       overrides=[*base, f"run_root={root}", f"name={name}", *extra])
    with Trainer(cfg) as trainer:
        trainer.train()
    with open(trainer.run_dir / log) as fh:
        return [float(row[column]) for row in csv.DictReader(fh) if row.get(column)]


def eval_returns(base: list[str], root, name: str, *extra: str) -> list[float]:
    return logged_column(base, root, name, *extra)


def tiny_overrides(root, *extra: str) -> list[str]:
    """A run small enough for a unit test: small nets, few envs, no progress bar or TensorBoard."""
    return [
        "env.id=minigrid:MiniGrid-Empty-5x5-v0",
        "env.num_envs=4",
        "env.max_episode_steps=10",
        "ppo.num_steps=32",
        "ppo.epochs=2",
        "ppo.num_minibatches=4",
        "model.hidden=[32]",
        "model.lstm_hidden=32",
        "intrinsic.rnd.hidden=[64]",
        "intrinsic.rnd.embed_dim=16",
        "intrinsic.rnd.epochs=1",
        "intrinsic.warmup_steps=8",
        "eval.num_envs=2",
        "eval.episodes=2",
        "eval.every_steps=0",
        "checkpoint_every_steps=0",
        "progress=false",
        "tensorboard=false",
        f"run_root={root}",
        *extra,
    ]


@pytest.fixture
def overrides(tmp_path):
    def make(*extra: str) -> list[str]:
        return tiny_overrides(tmp_path, *extra)

    return make
