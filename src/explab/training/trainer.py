"""The trainer: rollouts, intrinsic bonus, PPO update, evaluation, logging, checkpoints.

Read it top to bottom: ``collect`` fills a rollout, ``learn`` turns it into an update, and
``train`` schedules the two with evaluation and checkpoints. Everything a run needs to go on
exactly where it stopped (weights, optimisers, normalisers, RNGs, the environments'
own state, the recurrent state and the exploration maps) goes into one checkpoint.
"""

from __future__ import annotations

import signal
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from explab.agents import PPO, ActorCritic
from explab.config import Config, save_config
from explab.core.normalize import DiscountedReturnNormalizer
from explab.core.rollout import RolloutBuffer
from explab.core.seeding import rng_state, seed_everything, set_rng_state
from explab.envs import is_pixel_obs, make_vector_env
from explab.errors import ExplabError
from explab.intrinsic import check_method, make_intrinsic
from explab.training.checkpoint import load_checkpoint, save_checkpoint
from explab.training.evaluation import Evaluator
from explab.training.exploration import VisitTracker
from explab.training.metrics import MetricsLogger

CHECKPOINT = Path("checkpoints") / "latest.pt"


def default_run_dir(cfg: Config) -> Path:
    return Path(cfg.run_root) / cfg.name / f"seed_{cfg.seed}"


class Trainer:
    def __init__(self, cfg: Config, run_dir: str | Path | None = None, resume: bool = False) -> None:
        self.cfg = cfg
        self.run_dir = Path(run_dir) if run_dir is not None else default_run_dir(cfg)
        ckpt_path = self.run_dir / CHECKPOINT
        if not resume and ckpt_path.exists():
            raise ExplabError(
                f"run directory '{self.run_dir}' already holds a run. Resume it with "
                f"`explab train --resume {self.run_dir}`, or pick another name= or seed="
            )
        check_method(cfg.intrinsic.method)
        torch.set_num_threads(cfg.torch_threads)
        seed_everything(cfg.seed)
        self.envs = make_vector_env(cfg.env)
        self.evaluator: Evaluator | None = None
        try:
            self._setup(resume)
        except BaseException:
            self.envs.close()
            if self.evaluator is not None:
                self.evaluator.close()
            raise

    def _setup(self, resume: bool) -> None:
        cfg = self.cfg
        self.num_envs = N = cfg.env.num_envs
        self.obs_space = self.envs.single_observation_space
        self.action_space = self.envs.single_action_space
        pixels = is_pixel_obs(cfg.env)
        self.intrinsic = make_intrinsic(
            cfg.intrinsic.method, self.obs_space, self.action_space, N, cfg.intrinsic, pixels=pixels
        )
        self.policy = ActorCritic(self.obs_space, self.action_space, cfg.model, pixels)
        self.ppo = PPO(self.policy, cfg.ppo, use_intrinsic=self.intrinsic is not None, seed=cfg.seed)
        self.int_norm = DiscountedReturnNormalizer(N, cfg.ppo.int_gamma)
        self.buffer = RolloutBuffer(
            cfg.ppo.num_steps, N, self.obs_space.shape, torch.from_numpy(np.zeros(0, self.obs_space.dtype)).dtype
        )
        self.steps_per_update = N * cfg.ppo.num_steps
        self.num_updates = max(1, cfg.total_steps // self.steps_per_update)
        self.evaluator = Evaluator(cfg.env, cfg.eval.num_envs, seed=cfg.seed + 100_000)

        obs, info = self.envs.reset(seed=cfg.seed)
        self.layout = self.envs.call("layout")[0]
        self.visits = VisitTracker(self.layout["reachable"])
        self.obs = torch.from_numpy(obs)
        self.starts = torch.ones(N)
        self.state = self.policy.initial_state(N)
        self.visits.record(info["agent_pos"], 0)
        self.global_step = 0
        self.update_idx = 0
        self.eval_round = 0
        self.ep_return = np.zeros(N)
        self.last_eval: dict[str, float] = {}
        self.warmed_up = False

        resume_step = None
        if resume:
            self._load(load_checkpoint(self.run_dir / CHECKPOINT))
            resume_step = self.global_step
        else:
            save_config(cfg, self.run_dir / "config.yaml")
        self.logger = MetricsLogger(self.run_dir, resume_step, tensorboard=cfg.tensorboard)

    # ----------------------------------------------------------------------------- rollout
    def warmup(self) -> None:
        """Random-action steps that initialise the bonus model's observation normaliser
        (Burda et al.'s M steps). They train nothing and count no training steps."""
        steps = self.cfg.intrinsic.rnd.warmup_steps
        n_act = int(self.action_space.n)
        rng = np.random.default_rng(self.cfg.seed + 1)
        chunk = []
        for t in range(steps):
            obs, _, term, trunc, _ = self.envs.step(rng.integers(n_act, size=self.num_envs))
            chunk.append(torch.from_numpy(obs))
            if len(chunk) == self.cfg.ppo.num_steps or t == steps - 1:
                self.intrinsic.warmup(torch.cat(chunk))
                chunk = []
            self.obs = torch.from_numpy(obs)
            self.starts = torch.from_numpy((term | trunc).astype(np.float32))
        self.ep_return[:] = 0.0
        self.warmed_up = True

    def collect(self) -> dict[str, float]:
        buf, policy, N = self.buffer, self.policy, self.num_envs
        buf.start(self.obs, self.starts)
        finished_returns: list[float] = []
        finished_success: list[float] = []
        # Positions go to the visit tracker once per rollout, each with its own step.
        positions: list[np.ndarray] = []
        pos_steps: list[int] = []
        for t in range(buf.num_steps):
            with torch.inference_mode():
                action, logp, v_ext, v_int, self.state = policy.act(self.obs, self.starts, self.state)
            buf.actions[t] = action
            buf.logprobs[t] = logp
            buf.values_ext[t] = v_ext
            buf.values_int[t] = v_int

            obs, reward, term, trunc, info = self.envs.step(action.numpy())
            self.global_step += N
            done = term | trunc
            buf.rewards[t] = torch.from_numpy(reward)
            buf.terminated[t] = torch.from_numpy(term)
            buf.truncated[t] = torch.from_numpy(trunc)
            self.ep_return += reward
            positions.append(info["agent_pos"])
            pos_steps.append(self.global_step)
            if done.any():
                idx = np.flatnonzero(done)
                final = info["final_info"]
                positions.append(final["agent_pos"][idx])
                pos_steps.append(self.global_step)
                for i in idx:
                    buf.final_obs[(t, int(i))] = torch.from_numpy(np.asarray(info["final_obs"][i]))
                    finished_returns.append(float(self.ep_return[i]))
                    finished_success.append(float(final["is_success"][i]))
                tr = np.flatnonzero(trunc & ~term)
                if len(tr):
                    final_obs = torch.stack([buf.final_obs[(t, int(i))] for i in tr])
                    st = None if self.state is None else (self.state[0][:, tr], self.state[1][:, tr])
                    with torch.inference_mode():
                        v_final, _ = policy.values(final_obs, torch.zeros(len(tr)), st)
                    buf.final_values_ext[t, torch.from_numpy(tr)] = v_final
                self.ep_return[done] = 0.0
            self.obs = torch.from_numpy(obs)
            self.starts = torch.from_numpy(done.astype(np.float32))
            buf.obs[t + 1] = self.obs
            buf.episode_starts[t + 1] = self.starts
        self.visits.record(np.concatenate(positions),
                           np.repeat(np.asarray(pos_steps, dtype=np.int64), [len(p) for p in positions]))
        stats: dict[str, float] = {}
        if finished_returns:
            stats["train/episode_return"] = float(np.mean(finished_returns))
            stats["train/success"] = float(np.mean(finished_success))
            stats["train/episodes"] = float(len(finished_returns))
        return stats

    def learn(self, state0: Any) -> dict[str, float]:
        buf, cfg = self.buffer, self.cfg
        metrics: dict[str, float] = {}
        if self.intrinsic is not None:
            raw, m = self.intrinsic.process(buf.transitions())
            metrics.update(m)
            metrics["intrinsic/raw_mean"] = float(raw.mean())
            buf.int_rewards = self.int_norm(raw) if cfg.intrinsic.normalize else raw
            metrics["intrinsic/norm_mean"] = float(buf.int_rewards.mean())
        with torch.inference_mode():
            last_ext, last_int = self.policy.values(self.obs, self.starts, self.state)
        self.ppo.compute_advantages(buf, last_ext.clone(), last_int.clone())
        if cfg.ppo.anneal_lr:
            self.ppo.set_lr_fraction(1.0 - self.update_idx / self.num_updates)
        metrics.update(self.ppo.update(buf, state0))
        return metrics

    # ------------------------------------------------------------------------- schedule
    def train(self, stop_at_step: int | None = None, bar_position: int = 0) -> dict[str, float]:
        """Train to ``cfg.total_steps``; ``stop_at_step`` stops early at an update boundary
        with a checkpoint, as an interruption would.

        Ctrl-C finishes the current update, saves a checkpoint there and raises
        KeyboardInterrupt, so the resumed run is the same as an unbroken one; a second Ctrl-C
        stops at once, without a checkpoint.
        """
        cfg = self.cfg
        if self.intrinsic is not None and self.intrinsic.needs_warmup and not self.warmed_up:
            self.warmup()
        bar = None
        if cfg.progress:
            from tqdm.auto import tqdm

            bar = tqdm(total=self.num_updates * self.steps_per_update, initial=self.global_step,
                       unit="step", unit_scale=True, desc=cfg.name, dynamic_ncols=True,
                       position=bar_position)
        interrupted = False

        def on_sigint(signum: int, frame: Any) -> None:
            nonlocal interrupted
            if interrupted:
                raise KeyboardInterrupt
            interrupted = True

        in_main = threading.current_thread() is threading.main_thread()
        previous = signal.signal(signal.SIGINT, on_sigint) if in_main else None
        try:
            while self.update_idx < self.num_updates:
                if interrupted:
                    self.save()
                    raise KeyboardInterrupt
                if stop_at_step is not None and self.global_step >= stop_at_step:
                    self.save()
                    return self.last_eval
                t0 = time.perf_counter()
                state0 = None if self.state is None else (self.state[0].clone(), self.state[1].clone())
                before = self.global_step
                row = self.collect()
                row.update(self.learn(state0))
                self.update_idx += 1
                row["train/steps_per_s"] = (self.global_step - before) / (time.perf_counter() - t0)
                row["explore/coverage"] = self.visits.coverage
                self.logger.log("train", self.global_step, row)
                last = self.update_idx == self.num_updates
                if last or self._crossed(before, cfg.eval.every_steps):
                    self.evaluate()
                if last or self._crossed(before, cfg.checkpoint_every_steps):
                    self.save()
                if bar is not None:
                    bar.update(self.global_step - before)
                    post = {"sps": f"{row['train/steps_per_s']:.0f}"}
                    if self.last_eval:
                        post["eval_return"] = f"{self.last_eval['eval/return']:.3f}"
                        post["success"] = f"{self.last_eval['eval/success']:.2f}"
                    bar.set_postfix(post, refresh=False)
        finally:
            if in_main:
                signal.signal(signal.SIGINT, previous)
            if bar is not None:
                bar.close()
        return self.last_eval

    def _crossed(self, before: int, every: int) -> bool:
        return every > 0 and before // every != self.global_step // every

    def evaluate(self) -> dict[str, float]:
        self.last_eval = self.evaluator.run(
            self.policy, self.cfg.eval.episodes, self.cfg.eval.deterministic, self.eval_round
        )
        self.eval_round += 1
        self.logger.log("eval", self.global_step, self.last_eval)
        return self.last_eval

    # ------------------------------------------------------------------------ persistence
    def save(self) -> None:
        """One atomic checkpoint plus the exploration arrays of this moment."""
        payload = {
            "global_step": self.global_step,
            "update_idx": self.update_idx,
            "eval_round": self.eval_round,
            "warmed_up": self.warmed_up,
            "policy": self.policy.state_dict(),
            "ppo": self.ppo.state_dict(),
            "intrinsic": self.intrinsic.state_dict() if self.intrinsic is not None else None,
            "int_norm": self.int_norm.state_dict(),
            "rng": rng_state(),
            "env_states": list(self.envs.get_attr("state")),
            "obs": self.obs.clone(),
            "starts": self.starts.clone(),
            "state": self.state,
            "ep_return": self.ep_return.copy(),
            "visits": self.visits.state_dict(),
            "last_eval": dict(self.last_eval),
            "config": self.cfg.to_dict(),
        }
        save_checkpoint(self.run_dir / CHECKPOINT, payload)
        self.visits.save(self.run_dir / "exploration" / "visits.npz", self.layout)
        if self.logger.tb is not None:
            self.logger.tb.flush()

    def _load(self, ck: dict[str, Any]) -> None:
        self.global_step = ck["global_step"]
        self.update_idx = ck["update_idx"]
        self.eval_round = ck["eval_round"]
        self.warmed_up = ck["warmed_up"]
        self.policy.load_state_dict(ck["policy"])
        self.ppo.load_state_dict(ck["ppo"])
        if self.intrinsic is not None:
            if ck["intrinsic"] is None:
                raise ExplabError("the checkpoint was trained without an intrinsic method; the config asks for one")
            self.intrinsic.load_state_dict(ck["intrinsic"])
        self.int_norm.load_state_dict(ck["int_norm"])
        set_rng_state(ck["rng"])
        if all(state is None for state in ck["env_states"]):
            # A backend that cannot save its envs (envpool): go on from the fresh reset, as new
            # episodes; the run continues, but not bit for bit as an unbroken one would.
            self.ep_return[:] = 0.0
        else:
            self.envs.set_attr("state", ck["env_states"])
            self.obs, self.starts, self.state = ck["obs"], ck["starts"], ck["state"]
            self.ep_return = ck["ep_return"]
        self.visits.load_state_dict(ck["visits"])
        self.last_eval = ck["last_eval"]

    def close(self) -> None:
        self.logger.close()
        self.envs.close()
        self.evaluator.close()


def resume_config(run_dir: str | Path) -> Config:
    from explab.config import load_yaml, validate

    path = Path(run_dir) / "config.yaml"
    if not path.is_file():
        raise ExplabError(f"'{run_dir}' is not a run directory (no config.yaml). Pass the directory `explab train` printed")
    return validate(Config.from_dict(load_yaml(path)))

