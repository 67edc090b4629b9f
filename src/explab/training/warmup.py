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
#: a counted warm-up whose method reports metrics (EC's R-network losses and accuracies)
#: logs about this many rows of them, so that its pre-training has a curve
WARMUP_ROWS = 50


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
    rows = WarmupRows(tr, steps) if counts else None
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
                metrics = tr.intrinsic.warmup_rollout(torch.stack(chunk), torch.stack(starts))
                chunk, starts = [], []
                if rows is not None:
                    rows.add(metrics or {}, t + 1)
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
        if rows is not None and rows.logged:  # its rows hold its steps and their time, but the last few
            tr.warmup_span = rows.rest()
    if announce:
        tr.note(f"warm-up done in {took:.0f} s")


class WarmupRows:
    """The training log's rows of a counted warm-up: the method's metrics averaged over about
    ``steps / WARMUP_ROWS`` steps, each row with its own speed (so that the log's steps over
    speed stay the run's wall time, the warm-up's included); none where it reports none."""

    def __init__(self, tr: Trainer, steps: int) -> None:
        self.tr, self.steps = tr, steps
        self.every = max(1, steps // WARMUP_ROWS)
        self.pending: list[dict[str, float]] = []
        self.since, self.since_t = time.perf_counter(), 0
        self.logged = False

    def add(self, metrics: dict[str, float], t: int) -> None:
        """``metrics`` of the chunk that ended at warm-up step ``t`` (per env)."""
        if metrics:
            self.pending.append(metrics)
        if not self.pending or (t - self.since_t < self.every and t < self.steps):
            return
        row = {key: float(np.mean([m[key] for m in self.pending if key in m]))
               for key in dict.fromkeys(k for m in self.pending for k in m)}
        now = time.perf_counter()
        row["train/steps_per_s"] = (t - self.since_t) * self.tr.num_envs / max(now - self.since, 1e-9)
        self.tr.logger.log("train", self.tr.global_step, row)
        self.pending, self.since, self.since_t, self.logged = [], now, t, True

    def rest(self) -> tuple[int, float] | None:
        """The steps (all envs') and seconds after the last row, for the first training row."""
        left = (self.steps - self.since_t) * self.tr.num_envs
        return (left, time.perf_counter() - self.since) if left > 0 else None
