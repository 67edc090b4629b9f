"""Evaluation on separate environment instances, isolated from the training RNG."""

from __future__ import annotations

import numpy as np
import torch

from explab.agents.policy import ActorCritic
from explab.config import EnvConfig
from explab.envs import make_vector_env


class Evaluator:
    """Runs exactly ``episodes`` episodes, a fixed quota per environment so short episodes
    are not over-represented, and reports mean extrinsic return, success rate and length."""

    def __init__(self, env_cfg: EnvConfig, num_envs: int, seed: int) -> None:
        self.envs = make_vector_env(env_cfg, num_envs=num_envs, mode="sync")
        self.num_envs = num_envs
        self.seed = seed

    def run(self, policy: ActorCritic, episodes: int, deterministic: bool, round_: int = 0) -> dict[str, float]:
        n = self.num_envs
        quota = np.full(n, episodes // n)
        quota[: episodes % n] += 1
        seed = self.seed + 7919 * round_
        returns: list[float] = []
        lengths: list[int] = []
        successes: list[float] = []
        with torch.random.fork_rng(), torch.inference_mode():
            torch.manual_seed(seed)
            obs, _ = self.envs.reset(seed=seed)
            starts = torch.ones(n)
            state = policy.initial_state(n)
            ep_ret = np.zeros(n)
            ep_len = np.zeros(n, dtype=np.int64)
            done_count = np.zeros(n, dtype=np.int64)
            while (done_count < quota).any():
                action, _, _, _, state = policy.act(torch.from_numpy(obs), starts, state, deterministic)
                obs, reward, term, trunc, info = self.envs.step(action.numpy())
                ep_ret += reward
                ep_len += 1
                done = term | trunc
                for i in np.flatnonzero(done):
                    if done_count[i] < quota[i]:
                        returns.append(float(ep_ret[i]))
                        lengths.append(int(ep_len[i]))
                        final = info.get("final_info", {})
                        flag = final.get("is_success")
                        successes.append(float(flag[i]) if flag is not None else float(term[i] and reward[i] > 0))
                    done_count[i] += 1
                ep_ret[done] = 0.0
                ep_len[done] = 0
                starts = torch.from_numpy(done.astype(np.float32))
        return {
            "eval/return": float(np.mean(returns)),
            "eval/success": float(np.mean(successes)),
            "eval/length": float(np.mean(lengths)),
            "eval/episodes": float(len(returns)),
        }

    def close(self) -> None:
        self.envs.close()
