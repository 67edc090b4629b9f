"""The classic-control cases of ``benchmarks/peers/peers.py``: explab against Stable-Baselines3 on
Gymnasium's own envs, the same network and settings on both sides.

- ``mountaincar:gauss``: Gaussian PPO on ``MountainCarContinuous-v0`` against SB3 ``PPO``.
  The settings are those of the ``mountaincar-ppo`` preset, pinned here (8 envs x 256 steps,
  10 epochs x 8 minibatches of 256, lr 3e-4, gamma 0.99, lambda 0.95, clip 0.2 on the ratio
  and on the value, ent 0, vf 0.5, grad norm 0.5, advantages normalised, log-std starting at
  0). The network: explab's ``ActorCritic`` (one ``FlatEncoder``, [64, 64] ReLU with
  orthogonal init, shared by the Gaussian mean head and the value heads); on SB3's side the
  very same ``FlatEncoder`` as the shared features extractor, ``net_arch=[]`` (linear heads)
  and SB3's ``ortho_init`` (gains sqrt 2 / 0.01 / 1, as explab's). explab also carries its
  idle second value head ``V_int``.
- ``cartpole:dqn``: DQN on ``CartPole-v1`` against SB3 ``DQN``, the ``cartpole-dqn`` preset's
  settings (SB3 zoo's): 4 envs, a segment of 64 steps per env (SB3's ``train_freq=64``: 256
  transitions) then 128 gradient steps of batch 64, buffer 100k, learning starts at 1,000,
  the target network copied every 256 transitions, epsilon from 1 to 0.04 over the first 16 %
  of a nominal 100k-step run, lr 2.3e-3, gamma 0.99, grad norm 10, the Huber loss, an MLP of
  [256, 256] ReLU on both sides (SB3's ``MlpPolicy``, ``net_arch=[256, 256]``). explab's
  ``dqn.double`` is off: SB3's DQN is not double. SB3's epsilon follows its
  ``progress_remaining``, i.e. the ``total_timesteps`` of each ``learn`` call; timed in
  chunks, it is keyed to the steps taken of the nominal run instead, as one
  ``learn(100_000)`` call would see it and as explab's is.

- ``arm:gauss``: Gaussian PPO on the arm report's 7-DOF arm (``arm:Reach``) against SB3 ``PPO``,
  the ``arm-ppo`` preset's Table 1 settings: 5 envs x 512 steps, 10 epochs x 40 minibatches
  of 64, RMSprop 3e-4 (alpha 0.99, eps 1e-5), no annealing, a separate critic (SB3:
  ``share_features_extractor=False``, explab's ``FlatEncoder`` [200, 200] for each), the
  rewards scaled by their return's std and clipped at 10 (SB3: ``VecNormalize(norm_obs=False,
  norm_reward=True, clip_reward=10)``).
- ``arm:ddpg``: DDPG on ``arm:Reach`` against SB3 ``DDPG``, the ``arm-ddpg`` preset's: one
  env, 50 steps then 50 gradient steps of batch 64, [200, 200] ReLU actor and critic,
  RMSprop 3e-4 for both, tau 0.001, gamma 0.99, Ornstein-Uhlenbeck noise (sigma 0.2 of the
  half-range, theta 0.15, dt 0.01) in the [-1, 1] action scale on both sides; learning starts
  at 1,000 random steps (the preset's 10,000 would only lengthen the untimed warm-up).

Both sides step a vector of the same envs, built by the suite's ``make_env`` (for ``gym:``,
``explab.envs.gym.make_gym``)
(explab: Gymnasium's ``SyncVectorEnv``, SB3: its ``DummyVecEnv``). The modes are those of the
MiniGrid cases: ``same`` puts both on ``--threads`` torch threads, ``fast`` puts explab on
``--fast-threads`` and SB3 on torch's default. Classic control has no faster env path in
explab (no envpool for the gym suite, and a worker process's pipe round trip costs more than
stepping these envs), so the envs are the same in both modes.

Each trainer's time is split as it runs, per env step: env stepping (the vector env's
``step``), acting (explab's ``learner.act``; SB3 PPO's policy forward in ``collect_rollouts``,
SB3 DQN's ``_sample_action``), the rest of collection (buffers, bookkeeping; for SB3 also
``learn``'s own setup per call) and learning (explab's ``Trainer.learn``, SB3's ``train``).
"""

from __future__ import annotations

import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

from explab.config import Config


def sb3_ppo_settings(ppo: Any, num_envs: int) -> dict[str, Any]:
    """Stable-Baselines3 PPO's arguments for explab's ``ppo.`` section: the same schedule,
    batch, epochs, clipping and coefficients (the MiniGrid and classic-control races share it)."""
    lr = ppo.lr
    return {
        "learning_rate": (lambda frac: lr * frac) if ppo.anneal_lr else lr,
        "n_steps": ppo.num_steps,
        "batch_size": num_envs * ppo.num_steps // ppo.num_minibatches,
        "n_epochs": ppo.epochs,
        "gamma": ppo.gamma,
        "gae_lambda": ppo.gae_lambda,
        "clip_range": ppo.clip_coef,
        "clip_range_vf": ppo.clip_coef if ppo.clip_vloss else None,
        "normalize_advantage": ppo.norm_adv,
        "ent_coef": ppo.ent_coef,
        "vf_coef": ppo.vf_coef,
        "max_grad_norm": ppo.max_grad_norm,
        "target_kl": ppo.target_kl,
    }
from explab.envs.suite import get_suite
from explab.training import Trainer

CLASSIC_CASES = ("mountaincar:gauss", "cartpole:dqn", "arm:gauss", "arm:ddpg")


@dataclass(frozen=True)
class ClassicCase:
    key: str
    env_id: str  # with the suite prefix
    algo: str
    what: str  # the pair's name: "explab <what> vs <peer>"
    peer: str
    # explab's settings for the algorithm and network (the SB3 side is derived from the
    # built config, so the two cannot drift apart).
    overrides: tuple[str, ...] = field(default_factory=tuple)

    @property
    def env_name(self) -> str:
        return self.env_id.split(":", 1)[1]


CASES: dict[str, ClassicCase] = {
    "mountaincar:gauss": ClassicCase(
        "mountaincar:gauss", "gym:MountainCarContinuous-v0", "ppo", "Gaussian PPO", "Stable-Baselines3 PPO",
        (
            "env.num_envs=8", "model.encoder=mlp", "model.hidden=[64,64]", "model.log_std_init=0.0",
            "ppo.num_steps=256", "ppo.epochs=10", "ppo.num_minibatches=8", "ppo.lr=3e-4",
            "ppo.anneal_lr=true", "ppo.gamma=0.99", "ppo.gae_lambda=0.95", "ppo.clip_coef=0.2",
            "ppo.clip_vloss=true", "ppo.ent_coef=0.0", "ppo.vf_coef=0.5", "ppo.max_grad_norm=0.5",
            "ppo.norm_adv=true",
            # Never reached: the learning rate stays at ~its initial value, on both sides.
            "total_steps=1e12",
        ),
    ),
    "cartpole:dqn": ClassicCase(
        "cartpole:dqn", "gym:CartPole-v1", "dqn", "DQN", "Stable-Baselines3 DQN",
        (
            "env.num_envs=4", "model.encoder=mlp", "model.hidden=[256,256]",
            "dqn.num_steps=64", "dqn.gradient_steps=128", "dqn.lr=2.3e-3", "dqn.batch_size=64",
            "dqn.buffer_size=100000", "dqn.learning_starts=1000", "dqn.target_update_every=256",
            "dqn.eps_start=1.0", "dqn.eps_end=0.04", "dqn.eps_fraction=0.16", "dqn.gamma=0.99",
            "dqn.double=false", "dqn.max_grad_norm=10.0",
            # The nominal run the epsilon schedule spans (the preset's), on both sides.
            "total_steps=100000",
        ),
    ),
    "arm:gauss": ClassicCase(
        "arm:gauss", "arm:Reach", "ppo", "Gaussian PPO", "Stable-Baselines3 PPO",
        (
            "env.num_envs=5", "model.encoder=mlp", "model.hidden=[200,200]", "model.separate_critic=true",
            "model.log_std_init=0.0", "ppo.num_steps=512", "ppo.epochs=10", "ppo.num_minibatches=40",
            "ppo.lr=3e-4", "ppo.optimizer=rmsprop", "ppo.anneal_lr=false", "ppo.gamma=0.99",
            "ppo.gae_lambda=0.95", "ppo.clip_coef=0.2", "ppo.clip_vloss=true", "ppo.ent_coef=0.0",
            "ppo.vf_coef=0.5", "ppo.max_grad_norm=0.5", "ppo.norm_adv=true", "normalize_reward=true",
            "total_steps=1e12",
        ),
    ),
    "arm:ddpg": ClassicCase(
        "arm:ddpg", "arm:Reach", "ddpg", "DDPG", "Stable-Baselines3 DDPG",
        (
            "env.num_envs=1", "ddpg.num_steps=50", "ddpg.hidden=[200,200]", "ddpg.actor_lr=3e-4",
            "ddpg.critic_lr=3e-4", "ddpg.optimizer=rmsprop", "ddpg.tau=0.001", "ddpg.gamma=0.99",
            "ddpg.batch_size=64", "ddpg.buffer_size=200000", "ddpg.learning_starts=1000",
            "ddpg.noise=ou", "ddpg.noise_sigma=0.2", "ddpg.noise_theta=0.15", "ddpg.noise_dt=0.01",
            "total_steps=1e12",
        ),
    ),
}


def classic_overrides(case: ClassicCase, threads: int, seed: int) -> list[str]:
    return [
        f"algo={case.algo}",
        f"env.id={case.env_id}",
        "env.vectorization=sync",
        f"torch_threads={threads}",
        f"seed={seed}",
        "intrinsic.method=none",
        "progress=false",
        "tensorboard=false",
        "eval.every_steps=0",
        "checkpoint_every_steps=0",
        *case.overrides,
    ]


def settings(cfg: Config) -> dict[str, Any]:
    """What both sides are given, for the report."""
    sec = getattr(cfg, cfg.algo)
    keys = {k: v for k, v in vars(sec).items() if not k.startswith("_")}
    return {"env": cfg.env.id, "num_envs": cfg.env.num_envs, "hidden": list(cfg.model.hidden),
            "encoder": cfg.model.encoder, "algo": cfg.algo, cfg.algo: keys,
            **({"log_std_init": cfg.model.log_std_init} if cfg.algo == "ppo" else {}),
            **({"total_steps": cfg.total_steps} if cfg.algo == "dqn" else {})}


def warmup_updates(cfg: Config) -> int:
    """Untimed updates before the timed ones: one, or for DQN enough to pass learning_starts
    (before it SB3 acts at random without a forward pass and neither side trains), plus one."""
    if cfg.algo not in ("dqn", "ddpg"):
        return 1
    sec = getattr(cfg, cfg.algo)
    seg = cfg.env.num_envs * sec.num_steps
    return -(-sec.learning_starts // seg) + 1


# ------------------------------------------------------------------------------ profiling
class Phases:
    """Seconds in env stepping, in acting, in the rest of collection and in learning, and the
    env steps they cover; only while ``on``."""

    def __init__(self) -> None:
        self.on = False
        self.env_s = self.act_s = self.collect_s = self.learn_s = 0.0
        self.steps = 0

    def timed(self, fn: Callable[..., Any], phase: str) -> Callable[..., Any]:
        """``fn``, its time added to ``<phase>_s`` while on."""
        attr = f"{phase}_s"

        def wrapper(*a: Any, **k: Any) -> Any:
            if not self.on:
                return fn(*a, **k)
            t0 = time.perf_counter()
            try:
                return fn(*a, **k)
            finally:
                setattr(self, attr, getattr(self, attr) + time.perf_counter() - t0)

        return wrapper

    def result(self) -> dict[str, float]:
        n = max(1, self.steps)
        other = self.collect_s - self.env_s - self.act_s
        return {"env_us": 1e6 * self.env_s / n, "act_us": 1e6 * self.act_s / n,
                "collect_other_us": 1e6 * other / n, "learn_us": 1e6 * self.learn_s / n,
                "total_us": 1e6 * (self.collect_s + self.learn_s) / n}


# ---------------------------------------------------------------------------- contenders
class ClassicExplabContender:
    """explab's Trainer, whole updates (``collect`` + ``learn``) as peers.py times them."""

    def __init__(self, cfg: Config, label: str) -> None:
        self.label = label
        self.cfg = cfg
        self._tmp = tempfile.TemporaryDirectory(prefix="explab-peers-")
        self.trainer = Trainer(cfg, run_dir=Path(self._tmp.name) / "run")
        self.steps_per_update = self.trainer.steps_per_update
        policy = self.trainer.policy
        self.encoder = type(getattr(policy, "encoder", policy)).__name__
        self.threads = cfg.torch_threads
        self.env_desc = "Gymnasium"
        self.phases = Phases()
        tr = self.trainer
        tr.envs.step = self.phases.timed(tr.envs.step, "env")
        tr.learner.act = self.phases.timed(tr.learner.act, "act")

    def _update(self) -> None:
        tr, ph = self.trainer, self.phases
        st = tr.state
        state0 = None if st is None else (st[0].clone(), st[1].clone())
        t0 = time.perf_counter()
        tr.collect()
        t1 = time.perf_counter()
        tr.learn(state0)
        t2 = time.perf_counter()
        tr.update_idx += 1
        if ph.on:
            ph.collect_s += t1 - t0
            ph.learn_s += t2 - t1

    def prepare(self) -> None:
        for _ in range(warmup_updates(self.cfg)):
            self._update()

    def run(self, n_updates: int) -> tuple[int, float]:
        before = self.trainer.global_step
        self.phases.on = True
        t0 = time.perf_counter()
        try:
            for _ in range(n_updates):
                self._update()
        finally:
            dt = time.perf_counter() - t0
            self.phases.on = False
        n = self.trainer.global_step - before
        self.phases.steps += n
        return n, dt

    def close(self) -> None:
        try:
            self.trainer.close()
        finally:
            self._tmp.cleanup()


class _SB3Base:
    """SB3 on a ``DummyVecEnv`` of the same Gymnasium envs, timed ``learn`` calls; its
    ``env.step`` and ``train`` are wrapped to split the time."""

    model: Any

    def __init__(self, cfg: Config, label: str, threads: int) -> None:
        from stable_baselines3.common.vec_env import DummyVecEnv

        self.cfg = cfg
        self.label = label
        self.threads = threads
        self.env_desc = "Gymnasium"
        self.venv = DummyVecEnv([partial(get_suite(cfg).make_env, cfg)] * cfg.env.num_envs)
        if getattr(cfg, "normalize_reward", False):
            from stable_baselines3.common.vec_env import VecNormalize

            self.venv = VecNormalize(self.venv, norm_obs=False, norm_reward=True, clip_reward=10.0,
                                     gamma=getattr(cfg, cfg.algo).gamma)
        self.phases = Phases()

    def _instrument(self, actor: Any, act: str) -> None:
        """Time SB3's env steps, its acting (``actor.act``) and its ``train``."""
        ph, model = self.phases, self.model
        env = model.get_env()
        env.step = ph.timed(env.step, "env")
        setattr(actor, act, ph.timed(getattr(actor, act), "act"))
        model.train = ph.timed(model.train, "learn")

    def prepare(self) -> None:
        self.model.learn(total_timesteps=warmup_updates(self.cfg) * self.steps_per_update)

    def run(self, n_updates: int) -> tuple[int, float]:
        before = self.model.num_timesteps
        ph = self.phases
        learn_before = ph.learn_s
        ph.on = True
        t0 = time.perf_counter()
        try:
            self.model.learn(total_timesteps=n_updates * self.steps_per_update, reset_num_timesteps=False)
        finally:
            dt = time.perf_counter() - t0
            ph.on = False
        n = self.model.num_timesteps - before
        # Everything but train(): collection, and learn()'s own setup and logging.
        ph.collect_s += dt - (ph.learn_s - learn_before)
        ph.steps += n
        return n, dt

    def close(self) -> None:
        self.model.get_env().close()


class SB3GaussianPPOContender(_SB3Base):
    def __init__(self, cfg: Config, threads: int, extractor_class: type) -> None:
        from stable_baselines3 import PPO

        super().__init__(cfg, "Stable-Baselines3 PPO", threads)
        ppo, N = cfg.ppo, cfg.env.num_envs
        obs_shape = tuple(self.venv.observation_space.shape)
        optim: dict[str, Any] = {}
        if ppo.optimizer == "rmsprop":  # explab's rmsprop(): alpha 0.99, eps 1e-5 for PPO
            import torch

            optim = {"optimizer_class": torch.optim.RMSprop, "optimizer_kwargs": {"alpha": 0.99, "eps": 1e-5}}
        self.model = PPO(
            "MlpPolicy",
            self.venv,
            **sb3_ppo_settings(ppo, N),
            policy_kwargs={
                # explab's FlatEncoder, shared by actor and critic as in explab's ActorCritic.
                "features_extractor_class": extractor_class,
                "features_extractor_kwargs": {"hwc_shape": obs_shape, "hidden": list(cfg.model.hidden),
                                              "pixels": False, "name": cfg.model.encoder},
                "share_features_extractor": not cfg.model.separate_critic,
                "net_arch": [],
                **optim,
                "ortho_init": True,
                "log_std_init": cfg.model.log_std_init,
                "normalize_images": False,
            },
            device="cpu",
            seed=cfg.seed,
            verbose=0,
        )
        self.steps_per_update = N * ppo.num_steps
        self.encoder = type(self.model.policy.features_extractor.encoder).__name__
        # Acting: the policy's forward in collect_rollouts (sample, value, log-prob).
        self._instrument(self.model.policy, "forward")


class SB3DQNContender(_SB3Base):
    def __init__(self, cfg: Config, threads: int) -> None:
        from stable_baselines3 import DQN
        from stable_baselines3.common.utils import LinearSchedule

        super().__init__(cfg, "Stable-Baselines3 DQN", threads)
        dqn, N = cfg.dqn, cfg.env.num_envs
        self.model = DQN(
            "MlpPolicy",
            self.venv,
            learning_rate=dqn.lr,
            buffer_size=dqn.buffer_size,
            learning_starts=dqn.learning_starts,
            batch_size=dqn.batch_size,
            tau=1.0,
            gamma=dqn.gamma,
            train_freq=(dqn.num_steps, "step"),  # vector steps: num_steps x num_envs transitions
            gradient_steps=dqn.gradient_steps,
            target_update_interval=dqn.target_update_every,
            exploration_fraction=dqn.eps_fraction,
            exploration_initial_eps=dqn.eps_start,
            exploration_final_eps=dqn.eps_end,
            max_grad_norm=dqn.max_grad_norm,
            policy_kwargs={"net_arch": list(cfg.model.hidden)},
            device="cpu",
            seed=cfg.seed,
            verbose=0,
        )
        schedule = LinearSchedule(dqn.eps_start, dqn.eps_end, dqn.eps_fraction)
        total, model = float(cfg.total_steps), self.model
        # Epsilon by the steps taken of the nominal run, not by each learn call's own budget.
        model.exploration_schedule = lambda _progress: schedule(max(0.0, 1.0 - model.num_timesteps / total))
        self.steps_per_update = N * dqn.num_steps
        self.encoder = type(self.model.q_net).__name__
        # Acting: _sample_action, epsilon-greedy (one coin for all envs) through predict.
        self._instrument(self.model, "_sample_action")


class SB3DDPGContender(_SB3Base):
    def __init__(self, cfg: Config, threads: int) -> None:
        import numpy as np
        import torch
        from stable_baselines3 import DDPG
        from stable_baselines3.common.noise import OrnsteinUhlenbeckActionNoise

        super().__init__(cfg, "Stable-Baselines3 DDPG", threads)
        ddpg, N = cfg.ddpg, cfg.env.num_envs
        dim = int(np.prod(self.venv.action_space.shape))
        # SB3 adds its noise to the action scaled to [-1, 1], where explab's sigma is measured
        noise = OrnsteinUhlenbeckActionNoise(np.zeros(dim), ddpg.noise_sigma * np.ones(dim),
                                             theta=ddpg.noise_theta, dt=ddpg.noise_dt)
        optim: dict[str, Any] = {"optimizer_class": torch.optim.Adam}
        if ddpg.optimizer == "rmsprop":  # explab's rmsprop(): alpha 0.99, eps 1e-8
            optim = {"optimizer_class": torch.optim.RMSprop, "optimizer_kwargs": {"alpha": 0.99, "eps": 1e-8}}
        self.model = DDPG(
            "MlpPolicy",
            self.venv,
            learning_rate=ddpg.actor_lr,  # one rate for both networks in SB3; equal in the case
            buffer_size=ddpg.buffer_size,
            learning_starts=ddpg.learning_starts,
            batch_size=ddpg.batch_size,
            tau=ddpg.tau,
            gamma=ddpg.gamma,
            train_freq=(ddpg.num_steps, "step"),
            gradient_steps=ddpg.gradient_steps or N * ddpg.num_steps,
            action_noise=noise,
            policy_kwargs={"net_arch": list(ddpg.hidden), **optim},
            device="cpu",
            seed=cfg.seed,
            verbose=0,
        )
        self.steps_per_update = N * ddpg.num_steps
        self.encoder = "mlp " + "x".join(map(str, ddpg.hidden))
        self._instrument(self.model, "_sample_action")
