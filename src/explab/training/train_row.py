"""A training row of ``metrics.csv``: what the updates since the last row did. One row per
update, or one per ``log_every_steps`` (and at each checkpoint) summarising several: the
episodes that ended in them, each learner metric averaged over them, the speed over all of
them, and the exploration probe's coverage."""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

from explab.training.episodes import episode_row

if TYPE_CHECKING:
    from explab.training.trainer import Trainer


def log_train_row(tr: Trainer, since: float) -> dict[str, float]:
    """Log the row of ``tr``'s pending episodes and metrics (the updates since ``since``, a
    ``time.perf_counter()``), then start the next row afresh; the row."""
    row = episode_row(tr.pending_episodes, tr.success_seen)
    metrics = tr.pending_metrics
    if len(metrics) == 1:
        row.update(metrics[0])
    else:
        for key in dict.fromkeys(k for m in metrics for k in m):
            values = [m[key] for m in metrics if key in m]
            row[key] = sum(values) / len(values)
    # the steps learned since the row before (overlap: the rollout in flight is not yet),
    # and in the first row the counted warm-up's, so that steps over speed is wall time
    steps, seconds = len(metrics) * tr.steps_per_update, time.perf_counter() - since
    if tr.warmup_span is not None:
        steps, seconds = steps + tr.warmup_span[0], seconds + tr.warmup_span[1]
        tr.warmup_span = None
    row["train/steps_per_s"] = steps / seconds
    if tr.visits is not None:
        row["explore/coverage"] = tr.visits.coverage
        row.update(tr.visits.stats())
    tr.logger.log("train", tr.global_step - tr.in_flight, row)
    tr.pending_episodes, tr.pending_metrics = [], []
    return row
