"""Evaluation: the :class:`Evaluator`'s episodes on separate environment instances, isolated
from the training RNG, and a run's evaluation round (:func:`evaluate_run`): its row in
eval.csv and ``checkpoints/best.pt`` where it beats the best so far (:func:`eval_score`)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from explab.envs import make_vector_env
from explab.training.checkpoint import BEST_NAME, capture, write_checkpoint
from explab.training.episodes import EpisodeStats, extras_means, success_means

if TYPE_CHECKING:
    from explab.training.trainer import Trainer

#: the checkpoint of the best evaluation so far (:func:`eval_score`); a resume reads latest.pt
BEST = Path("checkpoints") / BEST_NAME


def eval_score(row: dict[str, float]) -> tuple[float, float]:
    """How evaluations rank for ``best.pt``: by success rate, then by mean return (success
    counts as 0 where the env reported none, so an env without success ranks by return)."""
    success = row.get("eval/success", 0.0)
    return (0.0 if math.isnan(success) else success, row["eval/return"])


class Evaluator:
    """Runs exactly ``episodes`` episodes, a fixed quota per environment so short episodes
    are not over-represented, and reports mean extrinsic return, success rate (where the
    suite defines success, :func:`~explab.training.episodes.success_means`), length, and the
    means of the suite's per-episode numbers."""

    def __init__(self, cfg: Any, num_envs: int, seed: int) -> None:
        self.envs = make_vector_env(cfg, num_envs=num_envs, mode="sync")
        self.num_envs = num_envs
        self.seed = seed

    def run(self, learner: Any, episodes: int, deterministic: bool, round_: int = 0,
            success_seen: bool = False) -> dict[str, float]:
        """``learner`` is anything with ``predict``, ``env_action`` and ``initial_state``;
        ``success_seen``: the env has reported ``is_success`` in this run before, so an
        episode without it is a failure, as in training."""
        n = self.num_envs
        quota = np.full(n, episodes // n)
        quota[: episodes % n] += 1
        seed = self.seed + 7919 * round_
        done_eps = []
        with torch.random.fork_rng(), torch.inference_mode():
            torch.manual_seed(seed)
            obs, _ = self.envs.reset(seed=seed)
            starts = torch.ones(n)
            state = learner.initial_state(n)
            book = EpisodeStats(n)
            done_count = np.zeros(n, dtype=np.int64)
            while (done_count < quota).any():
                action, state = learner.predict(torch.from_numpy(obs), starts, state, deterministic)
                obs, reward, term, trunc, info = self.envs.step(learner.env_action(action))
                for ep in book.step(reward, term, trunc, info):
                    if done_count[ep.env] < quota[ep.env]:
                        done_eps.append(ep)
                    done_count[ep.env] += 1
                starts = torch.from_numpy((term | trunc).astype(np.float32))
        out = {"eval/return": float(np.mean([e.ret for e in done_eps]))}
        out.update(success_means(done_eps, "eval", success_seen))
        out["eval/length"] = float(np.mean([e.length for e in done_eps]))
        out["eval/episodes"] = float(len(done_eps))
        out.update(extras_means(done_eps, "eval", taken=list(out)))
        return out

    def close(self) -> None:
        self.envs.close()


def evaluate_run(tr: Trainer) -> dict[str, float]:
    """Evaluate ``tr``'s learner now, on the run's clock: the row goes to eval.csv, and the
    whole checkpoint payload to ``best.pt`` where the score beats the best so far (kept in
    every checkpoint, so that a resume knows what best.pt has to beat)."""
    if tr.evaluator is None:
        return tr.last_eval
    with tr.clock.evaluation():
        tr.last_eval = tr.evaluator.run(
            tr.learner, tr.cfg.eval.episodes, tr.cfg.eval.deterministic, tr.eval_round,
            success_seen=tr.success_seen,
        )
    tr.success_seen = tr.success_seen or tr.last_eval.get("eval/success_reported", 0) > 0
    tr.eval_round += 1
    tr.logger.log("eval", tr.global_step, tr.last_eval)
    score = eval_score(tr.last_eval)
    if tr.best is None or score > tuple(tr.best["score"]):
        # as Stable-Baselines3's EvalCallback(best_model_save_path=...): the final policy
        # is often not the best one (DQN on CartPole can fall from 500 back to 130)
        tr.best = {"score": list(score), "step": tr.global_step}
        write_checkpoint(tr.run_dir / BEST, capture(tr))
    return tr.last_eval
