"""A trained policy from a run directory or checkpoint: evaluate it, act with it, watch it.

``explab.load(run).predict(obs, state, episode_start, deterministic)`` acts as
Stable-Baselines3's ``predict`` does, for feed-forward and recurrent policies alike.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from explab.config import Config, validate
from explab.errors import CheckpointError, ExplabError
from explab.registry import LEARNERS
from explab.training.checkpoint import load_checkpoint
from explab.training.evaluation import Evaluator


def resolve_checkpoint(path: str | Path) -> Path:
    path = Path(path)
    if path.is_dir():
        path = path / "checkpoints" / "latest.pt"
    return path


class Agent:
    """A trained learner with the observation and action spaces it was trained on."""

    def __init__(self, cfg: Config, learner: Any) -> None:
        self.cfg = cfg
        self.learner = learner
        self.observation_space = learner.obs_space
        self.action_space = learner.action_space

    def predict(self, obs: np.ndarray, state: Any = None, episode_start: np.ndarray | None = None,
                deterministic: bool = False) -> tuple[np.ndarray, Any]:
        """Actions for a batch of observations ``[N, ...]`` (or one, unbatched), and the next
        recurrent state to pass back in. ``episode_start`` marks envs whose episode just began
        (their recurrent state is reset); with no ``state`` every env starts afresh."""
        obs = np.asarray(obs, dtype=self.observation_space.dtype)
        single = obs.shape == self.observation_space.shape
        batch = obs[None] if single else obs
        n = len(batch)
        if state is None:
            state = self.learner.initial_state(n)
            starts = torch.ones(n)
        else:
            starts = torch.zeros(n) if episode_start is None else torch.as_tensor(
                np.asarray(episode_start, dtype=np.float32).reshape(n))
        with torch.inference_mode():
            action, state = self.learner.predict(torch.from_numpy(batch), starts, state, deterministic)
        out = self.learner.env_action(action)
        return (out[0] if single else out), state


def load(path: str | Path) -> Agent:
    """The trained agent of a run directory (its latest checkpoint) or of a checkpoint file."""
    from explab.envs import get_suite

    ck = load_checkpoint(resolve_checkpoint(path))
    try:
        cfg = validate(Config.from_dict(ck["config"]))
    except KeyError:
        raise CheckpointError(f"checkpoint '{path}' holds no config") from None
    suite = get_suite(cfg)
    envs = suite.make_vector_env(cfg, 1, mode="sync")
    obs_space, act_space = envs.single_observation_space, envs.single_action_space
    envs.close()
    learner = LEARNERS.get_or_raise(cfg.algo)(
        obs_space, act_space, cfg, suite.pixels(cfg), use_intrinsic=cfg.intrinsic.method != "none",
    )
    try:
        learner.load_state_dict(ck["learner"])
    except (KeyError, RuntimeError, ValueError) as err:
        raise CheckpointError(f"checkpoint '{path}' does not match its config's network: {err}") from None
    return Agent(cfg, learner)


def evaluate_checkpoint(path: str | Path, episodes: int = 50, deterministic: bool = False, seed: int = 12345) -> dict[str, float]:
    agent = load(path)
    torch.set_num_threads(agent.cfg.torch_threads)
    evaluator = Evaluator(agent.cfg, min(agent.cfg.eval.num_envs, episodes), seed=seed)
    try:
        return evaluator.run(agent.learner, episodes, deterministic)
    finally:
        evaluator.close()


def render_episodes(path: str | Path, out: str | Path, episodes: int = 1, deterministic: bool = False,
                    fps: int = 15, max_steps: int = 2_000, seed: int = 0) -> dict[str, float]:
    """Record ``episodes`` episodes of a trained policy as a GIF (or an MP4 where imageio's
    ffmpeg plugin is installed). Returns the episodes' mean return and frame count."""
    from explab.envs import get_suite

    out = Path(out)
    if out.suffix.lower() not in (".gif", ".mp4"):
        raise ExplabError(f"--out '{out}': write a .gif or an .mp4")
    agent = load(path)
    env = get_suite(agent.cfg).make_env(agent.cfg, render_mode="rgb_array")
    frames: list[np.ndarray] = []
    returns = []
    try:
        for ep in range(episodes):
            obs, _ = env.reset(seed=seed + ep)
            state, start, ret = None, True, 0.0
            frames.append(np.asarray(env.render()))
            for _ in range(max_steps):
                action, state = agent.predict(obs, state, np.array([start]), deterministic)
                obs, reward, term, trunc, _ = env.step(action)
                ret += float(reward)
                start = False
                frames.append(np.asarray(env.render()))
                if term or trunc:
                    break
            returns.append(ret)
    finally:
        env.close()
    out.parent.mkdir(parents=True, exist_ok=True)
    _write_video(frames, out, fps)
    return {"return": float(np.mean(returns)), "frames": float(len(frames))}


def _write_video(frames: list[np.ndarray], out: Path, fps: int) -> None:
    if out.suffix.lower() == ".gif":
        from PIL import Image

        images = [Image.fromarray(f.astype(np.uint8)) for f in frames]
        images[0].save(out, save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0)
        return
    try:
        import imageio.v2 as imageio

        imageio.mimwrite(out, frames, fps=fps)
    except Exception as err:  # noqa: BLE001  (no ffmpeg backend, or no imageio)
        raise ExplabError(f"cannot write '{out}' ({err}). Install imageio[ffmpeg], or write a .gif") from None
