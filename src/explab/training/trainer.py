"""The trainer: the loop of a run. ``collect`` fills a rollout (a segment, for off-policy
learners) with the learner's actions, ``learn`` scores it with the bonus and hands it to the
learner, and ``train`` schedules the two with evaluation, logging, checkpoints and signals.

What is not the loop has a room of its own (docs/architecture.md, layer 3): the parts, from
the config (``build``); the run directory, claimed, started or resumed, and saved
(``run_dir``); the bonus model's warm-up (``warmup``); the bonus in a rollout (``bonus``);
the checks that stop a diverged update (``divergence``); a metrics.csv row (``train_row``);
an evaluation and ``best.pt`` (``evaluation``); what a checkpoint holds (``checkpoint``).
A ``Trainer`` is a context manager: ``with Trainer(cfg) as tr: tr.train()`` closes its envs,
logs and lock however the block ends.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import torch

from explab.config import Config
from explab.core.rollout import RolloutBuffer
from explab.core.seeding import seed_everything
from explab.core.stopping import GracefulStop, shielded
from explab.envs import get_suite
from explab.registry import load_components
from explab.training.bonus import add_bonus
from explab.training.build import build_parts, default_name, default_run_dir
from explab.training.divergence import check_finite, check_update
from explab.training.episodes import Episode, EpisodeStats, episode_row, reports_success
from explab.training.evaluation import BEST, Evaluator, eval_score, evaluate_run
from explab.training.exploration import VisitTracker
from explab.training.metrics import ProgressBar
from explab.training.overlap import Collector, Rollout, sync_weights
from explab.training.run_dir import CHECKPOINT, claimed, log_note, open_run, resume_config, save_run
from explab.training.train_row import log_train_row
from explab.training.warmup import warm_up, warmup_per_env

# the trainer, and what other modules and tests import from here beside it
__all__ = ["BEST", "CHECKPOINT", "Trainer", "default_run_dir", "eval_score", "resume_config"]


class Trainer:
    def __init__(self, cfg: Config, run_dir: str | Path | None = None, resume: bool = False) -> None:
        self.cfg = cfg
        if run_dir is not None and cfg.name is None:
            cfg.name = default_name(cfg)  # config.yaml and the progress bar say what runs
        self.run_dir = Path(run_dir) if run_dir is not None else default_run_dir(cfg)
        self.envs: Any = None
        self.evaluator: Evaluator | None = None
        with claimed(self, resume) as self.lock:  # on a failure, nothing of the run is left
            load_components(cfg.imports)
            torch.set_num_threads(cfg.torch_threads)
            seed_everything(cfg.seed)
            self.suite = get_suite(cfg)
            with shielded():  # env processes stay out of a process group's signals; close() ends them
                self.envs = self.suite.make_vector_env(cfg, cfg.env.num_envs)
            self._setup(resume)

    def _setup(self, resume: bool) -> None:
        cfg = self.cfg
        self.num_envs = N = cfg.env.num_envs
        self.obs_space = self.envs.single_observation_space
        self.action_space = self.envs.single_action_space
        parts = build_parts(cfg, self.obs_space, self.action_space, self.suite.pixels(cfg))
        for name, part in parts.items():
            setattr(self, name, part)
        self.steps_per_update = N * self.learner.num_steps
        self.warmup_per_env = warmup_per_env(self.intrinsic, cfg)
        # A warm-up that counts (EC's pre-training) spends part of the run's steps budget.
        self.warmup_counted = (
            self.warmup_per_env * N if self.warmup_per_env and self.intrinsic.warmup_counts else 0
        )
        # Whole updates, rounded up: a run trains at least the total_steps it was asked for.
        self.num_updates = max(1, -(-(cfg.total_steps - self.warmup_counted) // self.steps_per_update))

        obs, info = self.envs.reset(seed=cfg.seed)
        self.probe = self.suite.probe(cfg, self.envs)
        self.visits = None if self.probe is None else VisitTracker.over(self.probe)
        if self.visits is not None:
            self.visits.record(self.probe.cells(obs, info), 0)
        self.obs = torch.from_numpy(obs)
        self.starts = torch.ones(N)
        self.state = self.learner.initial_state(N)
        self.global_step = 0  # steps collected (overlap: one rollout ahead of those learned)
        self.in_flight = 0  # steps collected but not yet learned (overlap's next rollout)
        self.update_idx = 0
        self.eval_round = 0
        self.episodes = EpisodeStats(N)
        # what the next metrics.csv row summarises (several updates with log_every_steps)
        self.pending_episodes: list[Episode] = []
        self.pending_metrics: list[dict[str, float]] = []
        self.last_eval: dict[str, float] = {}
        # whether the env has reported is_success in this run: from then on an episode that
        # ends without it is a failure, in training and evaluation alike
        self.success_seen = False
        # the best evaluation so far: {"score": eval_score(...), "step": ...}, kept in every
        # checkpoint so that a resume knows what best.pt has to beat
        self.best: dict[str, Any] | None = None
        self.warmed_up = False
        # the counted warm-up's (steps, seconds), for the first metrics row's speed: the
        # warm-up's steps are in that row's step, so its time must be too
        self.warmup_span: tuple[int, float] | None = None

        # a resume restores the state above from latest.pt; a new run saves its config.yaml
        self.logger, self.clock = open_run(self, resume)  # the clock: wall time, evaluation's share
        if self.precision.note is not None:
            self.note(self.precision.note)
        if self.final_step != cfg.total_steps and self.update_idx < self.num_updates:
            self.note(f"total_steps={cfg.total_steps:,} is not a whole number of updates of "
                      f"{self.steps_per_update:,} steps ({N} envs x {self.learner.num_steps}): "
                      f"{self.num_updates:,} updates run, to step {self.final_step:,}")

    @property
    def final_step(self) -> int:
        """The step the run ends at: the counted warm-up plus whole updates."""
        return self.warmup_counted + self.num_updates * self.steps_per_update

    def note(self, text: str) -> None:
        """A line for the user, kept in the run's log.txt too."""
        log_note(self.run_dir, self.global_step, text)

    # ----------------------------------------------------------------------------- rollout
    def warmup(self) -> None:
        """The bonus model's random-action warm-up (:mod:`explab.training.warmup`)."""
        warm_up(self)

    def collect(self, buf: RolloutBuffer | None = None, actor: Any = None) -> dict[str, float]:
        """Fill ``buf`` (the trainer's buffer) with ``actor``'s actions (the learner's;
        overlap's acting copy)."""
        buf = self.buffer if buf is None else buf
        learner, N = self.learner if actor is None else actor, self.num_envs
        buf.start(self.obs, self.starts)
        finished = []
        # Probe cells go to the visit tracker once per rollout, each with its own step.
        cells: list[np.ndarray] = []
        cell_steps: list[int] = []
        for t in range(buf.num_steps):
            with torch.inference_mode():
                action, extras, self.state = learner.act(self.obs, self.starts, self.state)
            buf.actions[t] = action
            for name, value in extras.items():
                getattr(buf, name)[t] = value

            obs, reward, term, trunc, info = self.envs.step(learner.env_action(action))
            self.global_step += N
            done = term | trunc
            buf.rewards[t] = torch.from_numpy(reward)
            buf.terminated[t] = torch.from_numpy(term)
            buf.truncated[t] = torch.from_numpy(trunc)
            if self.probe is not None:
                cells.append(self.probe.cells(obs, info))
                cell_steps.append(self.global_step)
            finished += self.episodes.step(reward, term, trunc, info)
            if done.any():
                idx = np.flatnonzero(done)
                if self.probe is not None:
                    cells.append(self.probe.final_cells(info, idx))
                    cell_steps.append(self.global_step)
                for i in idx:
                    buf.final_obs[(t, int(i))] = torch.from_numpy(np.asarray(info["final_obs"][i]))
                tr = np.flatnonzero(trunc & ~term)
                if len(tr):
                    final_obs = torch.stack([buf.final_obs[(t, int(i))] for i in tr])
                    st = None if self.state is None else (self.state[0][:, tr], self.state[1][:, tr])
                    with torch.inference_mode():
                        v_final = learner.final_values(final_obs, st)
                    if v_final is not None:
                        buf.final_values_ext[t, torch.from_numpy(tr)] = v_final
            self.obs = torch.from_numpy(obs)
            self.starts = torch.from_numpy(done.astype(np.float32))
            buf.obs[t + 1] = self.obs
            buf.episode_starts[t + 1] = self.starts
        if self.visits is not None:
            self.visits.record(np.concatenate(cells),
                               np.repeat(np.asarray(cell_steps, dtype=np.int64), [len(c) for c in cells]))
        self.pending_episodes += finished
        self.success_seen = self.success_seen or reports_success(finished)
        return episode_row(finished, self.success_seen)

    def learn(self, state0: Any, rollout: Rollout | None = None) -> dict[str, float]:
        """Score and learn the trainer's buffer, just collected (state0: the recurrent state
        it began with), or ``rollout`` (overlap: collected while the last update ran)."""
        if rollout is None:
            rollout = Rollout(self.buffer, state0, self.obs, self.starts, self.state, 0)
        buf, cfg = rollout.buf, self.cfg
        metrics: dict[str, float] = {}
        if self.ext_norm is not None:
            buf.rewards = self.ext_norm(buf.rewards, dones=buf.dones, clip=10.0)
        if self.intrinsic is not None:
            metrics.update(add_bonus(buf, self.intrinsic, self.int_norm, self.ext_norm,
                                     cfg.intrinsic.normalize, self.int_episodic,
                                     partial(check_finite, self)))
        metrics.update(self.learner.learn(buf, rollout.obs, rollout.starts, rollout.state,
                                          rollout.state0, progress=self.update_idx / self.num_updates))
        check_update(self, metrics)  # a DivergenceError before anything of this update is written
        return metrics

    # ------------------------------------------------------------------------- schedule
    def train(self, stop_at_step: int | None = None, bar_position: int = 0,
              on_checkpoint: Callable[[Trainer], None] | None = None) -> dict[str, float]:
        """Train to ``cfg.total_steps``; ``stop_at_step`` stops early at an update boundary
        with a checkpoint, as an interruption would. ``on_checkpoint`` is called after each
        checkpoint, when the run directory is consistent with it (a sweep archives the run's
        progress there, so a machine that is not kept loses no curve).

        Ctrl-C (or SIGTERM, SIGHUP) finishes the current update, saves a checkpoint there and
        raises KeyboardInterrupt (``core.stopping.Stopped``), so the resumed run is the same as
        an unbroken one; a second one stops at once, without a checkpoint.
        """
        cfg = self.cfg
        self.clock.start()  # the warm-up (EC's pre-training) is the run's time too
        if self.intrinsic is not None and self.intrinsic.needs_warmup and not self.warmed_up:
            self.warmup()
        bar = ProgressBar(self.final_step, self.global_step, cfg.name, bar_position) if cfg.progress else None
        sps = math.nan  # steps/s of the last logged row, for the progress bar
        stop = GracefulStop().install()
        first_update = self.update_idx
        # overlap: the next rollout is collected in a forked process while this one learns
        collector = Collector(self) if cfg.overlap else None
        self.collector = collector
        try:
            pending: Rollout | None = None  # overlap: collected, not yet learned
            while self.update_idx < self.num_updates:
                if pending is None:
                    if stop.requested:
                        self._checkpoint(on_checkpoint)
                        raise stop.stopped()
                    if stop_at_step is not None and self.global_step >= stop_at_step:
                        self._checkpoint(on_checkpoint)
                        return self.last_eval
                if not self.pending_metrics:
                    row_since = time.perf_counter()
                if pending is not None:
                    rollout = pending
                elif collector is not None:
                    sync_weights(self.actor, self.learner)
                    collector.start(self.buffer)
                    rollout = collector.finish()
                else:
                    rollout = self._collect_rollout(self.buffer)
                before = rollout.before
                last = self.update_idx + 1 == self.num_updates
                checkpoint = last or self._crossed(before, cfg.checkpoint_every_steps)
                evaluate = last or self._crossed(before, cfg.eval.every_steps)
                # Nothing is in flight at a checkpoint, an evaluation or a stop.
                drain = (checkpoint or evaluate or stop.requested or (
                    stop_at_step is not None and self.global_step + self.steps_per_update >= stop_at_step))
                if collector is not None and not drain:
                    sync_weights(self.actor, self.learner)  # before this update changes them
                    collector.start(self.spare_buffer if rollout.buf is self.buffer else self.buffer)
                    self.pending_metrics.append(self.learn(rollout.state0, rollout))
                    pending = collector.finish()
                else:
                    pending = None
                    self.pending_metrics.append(self.learn(rollout.state0, rollout))
                self.update_idx += 1
                self.in_flight = 0 if pending is None else self.steps_per_update
                if cfg.log_every_steps <= 0 or checkpoint or self._crossed(before, cfg.log_every_steps):
                    sps = log_train_row(self, row_since)["train/steps_per_s"]
                if evaluate:
                    self.evaluate()
                if checkpoint:
                    self._checkpoint(on_checkpoint)
                if bar is not None:
                    bar.update(self.global_step - before - self.in_flight, sps, self.last_eval,
                               self.clock.now().evaluation_share)
        finally:
            if collector is not None:
                collector.close()
                self.collector = None
            stop.restore()
            if bar is not None:
                bar.close()
            self.clock.stop()
            self.clock.save()
        if self.update_idx > first_update:
            self.note(f"trained to step {self.global_step:,}: {self.clock.now().summary()}")
        return self.last_eval

    def _collect_rollout(self, buf: RolloutBuffer) -> Rollout:
        """Collect into ``buf`` here and keep what its update needs of the moment it ended."""
        before = self.global_step
        state0 = None if self.state is None else (self.state[0].clone(), self.state[1].clone())
        self.collect(buf)
        return Rollout(buf, state0, self.obs, self.starts, self.state, before)

    def _crossed(self, before: int, every: int) -> bool:
        return every > 0 and before // every != self.global_step // every

    def evaluate(self) -> dict[str, float]:
        """Evaluate now: eval.csv's row, and best.pt where it beats the best so far."""
        return evaluate_run(self)

    # ------------------------------------------------------------------------ persistence
    def save(self) -> None:
        """One atomic checkpoint plus the files of this moment (:func:`~.run_dir.save_run`)."""
        save_run(self)

    def _checkpoint(self, hook: Callable[[Trainer], None] | None) -> None:
        self.save()
        if hook is not None:
            hook(self)

    def __enter__(self) -> Trainer:  # noqa: PYI034
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self.logger.close()
        self.envs.close()
        if self.evaluator is not None:
            self.evaluator.close()
        self.lock.release()

