"""Evaluation on separate environment instances, isolated from the training RNG."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from explab.envs import make_vector_env
from explab.training.episodes import EpisodeStats, extras_means, success_means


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
