"""The warm-up: random-action steps for the bonus model before the first update. They are
Burda et al.'s M steps that initialise RND's observation normaliser (counting no training
steps), or EC's R-network pre-training (counted, where the method says ``warmup_counts``:
added to ``global_step``, as the EC paper shifts its curves by them)."""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

import numpy as np
import torch

from explab.core.stopping import GracefulStop, Stopped
from explab.nets.heads import random_actions

if TYPE_CHECKING:
    from explab.config import Config
    from explab.intrinsic.base import IntrinsicReward
    from explab.training.trainer import Trainer

#: a warm-up this long (all envs' steps) is announced: no metrics row is logged until it ends
WARMUP_NOTE_STEPS = 10_000
#: an announced warm-up notes its progress this many times (a sweep's progress line reads it)
WARMUP_NOTES = 10


def warmup_per_env(intrinsic: IntrinsicReward | None, cfg: Config, wanted_only: bool = True) -> int:
    """Random-action steps per env of the warm-up: the method's own number, else
    ``intrinsic.warmup_steps``; 0 (with ``wanted_only``) for a method that wants none."""
    if intrinsic is None or (wanted_only and not intrinsic.needs_warmup):
        return 0
    wanted = intrinsic.warmup_steps_per_env(cfg.env.num_envs)
    return int(cfg.intrinsic.warmup_steps) if wanted is None else int(wanted)


def warm_up(tr: Trainer) -> None:
    """Step ``tr``'s envs with random actions and hand each rollout's worth to its bonus
    model; a stop here is not saved (the run starts again from step 0, and says so)."""
    steps = warmup_per_env(tr.intrinsic, tr.cfg, wanted_only=False)
    N = tr.num_envs
    counts = bool(tr.intrinsic is not None and tr.intrinsic.warmup_counts)
    if counts and tr.warmup_counted >= tr.cfg.total_steps:
        tr.note(f"the warm-up's {tr.warmup_counted} counted steps are not below total_steps="
                f"{tr.cfg.total_steps}: one update follows it")
    announce = steps * N >= WARMUP_NOTE_STEPS  # minutes before the first logged row
    if announce:
        tr.note(f"warm-up: {steps * N:,} random-action steps for the bonus model "
                f"before the first update{' (counted in total_steps)' if counts else ''}")
    t0 = time.monotonic()
    rng = np.random.default_rng(tr.cfg.seed + 1)
    chunk: list[torch.Tensor] = []
    starts: list[torch.Tensor] = []
    every = max(1, steps // WARMUP_NOTES) if announce else 0
    total = steps * N
    # A stop here cannot be saved: the bonus model's half-trained state and its pairs
    # are not checkpointed, so the user is told the run will start over.
    stop = GracefulStop().install()
    try:
        for t in range(steps):
            if stop.requested:
                tr.note(f"stopped in the warm-up at {t * N:,} of {total:,} steps: a "
                        "warm-up keeps no checkpoint (the first one is written after it), so "
                        "the run will start again from step 0")
                raise Stopped(stop.signum, saved=False)
            obs, _, term, trunc, _ = tr.envs.step(random_actions(tr.action_space, rng, N))
            tr.obs = torch.from_numpy(obs)
            tr.starts = torch.from_numpy((term | trunc).astype(np.float32))
            chunk.append(tr.obs)
            starts.append(tr.starts)
            if counts:
                tr.global_step += N
            if len(chunk) == tr.learner.num_steps or t == steps - 1:
                tr.intrinsic.warmup_rollout(torch.stack(chunk), torch.stack(starts))
                chunk, starts = [], []
            if every and (t + 1) % every == 0 and t + 1 < steps:
                took = time.monotonic() - t0
                tr.note(f"warm-up: {(t + 1) * N:,} of {total:,} steps in "
                        f"{took / 60:.1f} min, about {took * (steps - t - 1) / (t + 1) / 60:.1f} min left")
    finally:
        stop.restore()
    tr.episodes.reset()
    tr.warmed_up = True
    took = time.monotonic() - t0
    if counts:
        tr.warmup_span = (steps * N, took)
    if announce:
        tr.note(f"warm-up done in {took:.0f} s")
