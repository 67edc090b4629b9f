"""Load a trained policy from a run directory or checkpoint file, for evaluation."""

from __future__ import annotations

from pathlib import Path

import torch

from explab.agents import ActorCritic
from explab.config import Config, validate
from explab.envs import is_pixel_obs, make_vector_env
from explab.errors import CheckpointError
from explab.training.checkpoint import load_checkpoint
from explab.training.evaluation import Evaluator


def resolve_checkpoint(path: str | Path) -> Path:
    path = Path(path)
    if path.is_dir():
        path = path / "checkpoints" / "latest.pt"
    return path


def load_policy(path: str | Path) -> tuple[Config, ActorCritic]:
    ck = load_checkpoint(resolve_checkpoint(path))
    try:
        cfg = validate(Config.from_dict(ck["config"]))
    except KeyError:
        raise CheckpointError(f"checkpoint '{path}' holds no config") from None
    envs = make_vector_env(cfg.env, num_envs=1, mode="sync")
    policy = ActorCritic(
        envs.single_observation_space, envs.single_action_space, cfg.model, is_pixel_obs(cfg.env)
    )
    envs.close()
    try:
        policy.load_state_dict(ck["policy"])
    except (KeyError, RuntimeError) as err:
        raise CheckpointError(f"checkpoint '{path}' does not match its config's network: {err}") from None
    return cfg, policy


def evaluate_checkpoint(path: str | Path, episodes: int = 50, deterministic: bool = False, seed: int = 12345) -> dict[str, float]:
    cfg, policy = load_policy(path)
    torch.set_num_threads(cfg.torch_threads)
    evaluator = Evaluator(cfg.env, min(cfg.eval.num_envs, episodes), seed=seed)
    try:
        return evaluator.run(policy, episodes, deterministic)
    finally:
        evaluator.close()
