"""What a run is made of, assembled from its config: its name and directory, then the bonus,
the learner, their precision, the reward normalisers, the rollout buffers and the
evaluator, on envs the trainer has made. The trainer is the loop over these parts."""

from __future__ import annotations

import itertools
import re
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from explab.config import Config
from explab.core.normalize import DiscountedReturnNormalizer
from explab.core.precision import Precision
from explab.core.rollout import RolloutBuffer
from explab.intrinsic import make_intrinsic
from explab.intrinsic.base import IntrinsicReward
from explab.nets.heads import action_layout
from explab.registry import LEARNERS, split_env_id
from explab.training.evaluation import Evaluator
from explab.training.overlap import acting_copy


def default_name(cfg: Config) -> str:
    """The env's and the method's names, as a run directory spells them:
    ``cartpole-v1-ppo``, ``minigrid-doorkey-5x5-v0-ppo-rnd``."""
    parts = [split_env_id(cfg.env.id)[1], cfg.algo]
    if cfg.intrinsic.method != "none":
        parts.append(cfg.intrinsic.method)
    return re.sub(r"[^a-z0-9.]+", "-", "-".join(parts).lower()).strip("-")


def default_run_dir(cfg: Config) -> Path:
    """``run_root/name/seed_<seed>``. A config without a name is given :func:`default_name`,
    numbered (``-2``, ``-3``, ...) while that name's run of this seed exists: a second run of
    the same command is a new run, not one refused for its directory. Seeds of one command
    share a name, so that ``explab plot`` averages them."""
    if cfg.name is None:
        base, root = default_name(cfg), Path(cfg.run_root)
        names = itertools.chain([base], (f"{base}-{k}" for k in itertools.count(2)))
        cfg.name = next(n for n in names if not (root / n / f"seed_{cfg.seed}").exists())
    return Path(cfg.run_root) / cfg.name / f"seed_{cfg.seed}"


@dataclass
class Parts:
    """The trainer's parts; it holds each as an attribute of the same name."""

    intrinsic: IntrinsicReward | None
    #: whether the bonus's return (its GAE and its normaliser's) restarts at episode ends
    int_episodic: bool
    learner: Any
    policy: Any
    precision: Precision
    int_norm: DiscountedReturnNormalizer
    ext_norm: DiscountedReturnNormalizer | None
    buffer: RolloutBuffer
    #: overlap: the buffer the acting copy fills while the learner trains on the other
    spare_buffer: RolloutBuffer | None
    #: who acts: the learner, or overlap's acting copy of its policy
    actor: Any
    evaluator: Evaluator | None

    def items(self) -> list[tuple[str, Any]]:
        return [(f.name, getattr(self, f.name)) for f in fields(self)]


def _buffer(learner: Any, num_envs: int, obs_space: gym.Space, action_space: gym.Space) -> RolloutBuffer:
    act_shape, act_dtype = action_layout(action_space)
    return RolloutBuffer(learner.num_steps, num_envs, obs_space.shape,
                         torch.from_numpy(np.zeros(0, obs_space.dtype)).dtype,
                         action_shape=act_shape, action_dtype=act_dtype)


def build_parts(cfg: Config, obs_space: gym.Space, action_space: gym.Space, pixels: bool) -> Parts:
    """Every part of a run but its envs, each as the config says."""
    N = cfg.env.num_envs
    intrinsic = make_intrinsic(cfg.intrinsic.method, obs_space, action_space, N, cfg.intrinsic,
                               pixels=pixels, device=cfg.device)
    # An episodic bonus (EC's) has an episodic return: its GAE and its normaliser's
    # discounted return both restart at episode ends; RND's, ICM's and SGEM's run on.
    int_episodic = bool(intrinsic is not None and (
        intrinsic.episodic if cfg.intrinsic.episodic is None else cfg.intrinsic.episodic))
    learner = LEARNERS.get_or_raise(cfg.algo)(
        obs_space, action_space, cfg, pixels, use_intrinsic=intrinsic is not None,
        int_episodic=int_episodic,
    )
    policy = getattr(learner, "policy", None)
    if intrinsic is not None:  # SGEM's embed=policy reads the policy's features
        intrinsic.share_encoder(getattr(policy, "encoder", None))
    precision = Precision(cfg.precision, cfg.device)
    learner.amp = precision
    if intrinsic is not None:
        intrinsic.amp = precision
    # overlap: a second buffer, filled while the learner trains on the first, by a copy of
    # the policy (explab/training/overlap.py)
    return Parts(
        intrinsic=intrinsic, int_episodic=int_episodic, learner=learner, policy=policy,
        precision=precision,
        int_norm=DiscountedReturnNormalizer(N, cfg.intrinsic.gamma),
        ext_norm=DiscountedReturnNormalizer(N, learner.section.gamma) if cfg.normalize_reward else None,
        buffer=_buffer(learner, N, obs_space, action_space),
        spare_buffer=_buffer(learner, N, obs_space, action_space) if cfg.overlap else None,
        actor=acting_copy(learner, cfg.seed + 7_919) if cfg.overlap else learner,
        # eval.episodes=0: no evaluation at all (a task without reward has nothing to measure)
        evaluator=Evaluator(cfg, cfg.eval.num_envs, seed=cfg.seed + 100_000) if cfg.eval.episodes > 0 else None,
    )
