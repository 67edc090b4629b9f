"""What SGEM's bonus pays for on lab3d Explore Goal Locations: its trained model's prediction
error along episodes of several policies (SGEM's own, LSTM-A2C's, ...), and what they look at.

    PYTHONPATH=src python benchmarks/diagnoses/lab3d_bonus_views.py SGEM_RUN POLICY_RUN [POLICY_RUN ...] \
        [--episodes 3] [--figure views.png]

A diagnosis, not a benchmark: when SGEM's policy scores less than a policy with no bonus, it
tells apart a bonus that steers away from the goal (lower after the goal's warp, lower near
the goal) from one that pays for views the goal is not in. Per policy it prints the bonus per
step, its split around the goal, the frames' pixel contrast and the bonus by contrast quartile;
``--figure`` draws frames from one episode of each policy. Reads the runs' latest checkpoints
(kept in the run directory; the lab3d studies archive no checkpoints).
"""

from __future__ import annotations

import argparse
import io
from dataclasses import dataclass, field

import numpy as np
import torch

from explab.config import Config, validate
from explab.core.rollout import Transitions
from explab.envs import get_suite
from explab.errors import ExplabError
from explab.intrinsic import make_intrinsic
from explab.intrinsic.sgem import SGEM
from explab.training.checkpoint import load_checkpoint
from explab.training.loading import Agent, load, resolve_checkpoint

CHUNK = 20  # transitions per pass of the SGEM model, as in training
AFTER_WARP = 10  # steps after a goal's warp that count as "after the warp"
NEAR = 192.0  # map units (1.5 cells) from the goal that count as "near it"


@dataclass
class Trace:
    """Per-step records of one policy's episodes."""

    bonus: list[float] = field(default_factory=list)
    since_goal: list[int] = field(default_factory=list)
    to_goal: list[float] = field(default_factory=list)
    contrast: list[float] = field(default_factory=list)
    returns: list[float] = field(default_factory=list)
    frames: list[tuple[np.ndarray, float]] = field(default_factory=list)


def sgem_model(run: str) -> tuple[SGEM, Config]:
    ck = load_checkpoint(resolve_checkpoint(run))
    cfg = validate(Config.from_dict(ck["config"]))
    if cfg.intrinsic.method != "sgem" or not cfg.env.id.startswith("lab3d:"):
        raise ExplabError(f"{run} is a {cfg.intrinsic.method} run on {cfg.env.id}: give an SGEM run on lab3d")
    env = get_suite(cfg).make_env(cfg)
    model = make_intrinsic("sgem", env.observation_space, env.action_space, 1, cfg.intrinsic, pixels=True)
    env.close()
    model.load_state_dict(ck["intrinsic"])
    model.env_state = model.initial_state()  # one env, from an episode's start
    return model, cfg


def bonuses(model: SGEM, obs: torch.Tensor, actions: list[int]) -> np.ndarray:
    """The model's bonus for each transition of one episode (NaN where it has no context yet),
    in training's chunks, its belief carried from one to the next."""
    model.env_state = model.initial_state()
    out: list[np.ndarray] = []
    for i in range(0, len(actions), CHUNK):
        j = min(i + CHUNK, len(actions))
        starts = torch.zeros(j - i, 1)
        starts[0] = float(i == 0)
        batch = Transitions.from_next_obs(obs[i:j, None], obs[i + 1:j + 1, None],
                                          actions=torch.tensor(actions[i:j])[:, None],
                                          episode_starts=starts, dones=torch.zeros(j - i, 1))
        with torch.no_grad():
            p = model._pass(batch, sample=False)
        model.env_state = p.state
        out.append(torch.where(p.valid > 0, p.bonus, torch.nan)[:, 0].numpy())
    return np.concatenate(out)


def trace(model: SGEM, cfg: Config, agent: Agent, episodes: int, seed: int, shots: int) -> Trace:
    env = get_suite(cfg).make_env(cfg, render_mode="rgb_array")
    tr = Trace()
    try:
        for ep in range(episodes):
            obs, info = env.reset(seed=seed + ep)
            state, start, since, ret = None, True, 10**9, 0.0
            goal = np.asarray(env.unwrapped.layout.goal, dtype=float)[:2]  # it stays put all episode
            seen, actions, limit = [obs], [], env.unwrapped.max_episode_steps
            for t in range(limit):
                a, state = agent.predict(obs, state, np.array([start]), False)
                start = False
                obs, r, term, trunc, info = env.step(a)
                ret += float(r)
                since = 0 if r > 0 else since + 1
                tr.since_goal.append(since)
                tr.to_goal.append(float(np.abs(info["position"][:2] - goal).max()))
                tr.contrast.append(float(obs.astype(np.float32).std()))
                if ep == 0 and len(tr.frames) < shots and t % max(1, limit // shots) == limit // (2 * shots):
                    tr.frames.append((np.asarray(env.render()), tr.contrast[-1]))
                seen.append(obs)
                actions.append(int(a))
                if term or trunc:
                    break
            tr.bonus += list(bonuses(model, torch.from_numpy(np.stack(seen)), actions))
            tr.returns.append(ret)
    finally:
        env.close()
    return tr


def _mean(x: np.ndarray) -> str:
    return f"{np.nanmean(x):.2f}" if np.isfinite(x).any() else "–"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("sgem_run")
    ap.add_argument("policy_runs", nargs="+")
    ap.add_argument("--episodes", type=int, default=3)
    ap.add_argument("--seed", type=int, default=200, help="the mazes: episode k resets with seed + k")
    ap.add_argument("--figure", help="a PNG of frames from each policy's first episode")
    args = ap.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    model, cfg = sgem_model(args.sgem_run)
    print(f"SGEM model: {args.sgem_run}; {args.episodes} episodes per policy, mazes of seeds {args.seed}+")
    print("| policy | step | return/ep | bonus/step | after a goal's warp | near the goal | elsewhere "
          "| frame contrast (pixel std) | bonus by contrast quartile |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---|")
    rows = []
    for run in args.policy_runs:
        agent = load(run)
        tr = trace(model, cfg, agent, args.episodes, args.seed, 6 if args.figure else 0)
        b, w, d, c = (np.asarray(v) for v in (tr.bonus, tr.since_goal, tr.to_goal, tr.contrast))
        q = np.quantile(c, [0.25, 0.5, 0.75])
        bins = np.digitize(c, q)
        by_q = " / ".join(_mean(b[bins == k]) for k in range(4))
        away = w >= AFTER_WARP
        print(f"| {run} | {agent.step:,} | {np.mean(tr.returns):.1f} | {np.nanmean(b):.2f} | {_mean(b[~away])} "
              f"| {_mean(b[away & (d < NEAR)])} | {_mean(b[away & (d >= NEAR)])} | {c.mean():.1f} "
              f"(quartiles {q[0]:.1f}, {q[1]:.1f}, {q[2]:.1f}) | {by_q} |")
        rows.append((run, tr.frames))
    if args.figure:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        from PIL import Image

        cols = max(len(f) for _, f in rows)
        fig, axes = plt.subplots(len(rows), cols, figsize=(2 * cols, 2.2 * len(rows)), squeeze=False)
        for r, (run, frames) in enumerate(rows):
            name = run.rstrip("/").split("/")[-2] if "seed_" in run else run
            for k, ax in enumerate(axes[r]):
                ax.axis("off")
                if k < len(frames):
                    ax.imshow(frames[k][0])
                    ax.set_title(f"{name}: contrast {frames[k][1]:.0f}", fontsize=8)
        fig.tight_layout()
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=60)
        # a palette of 64 colours: the game's few textures survive it, the file is a tenth
        Image.open(buf).convert("RGB").quantize(64).save(args.figure, optimize=True)
        print(f"frames: {args.figure}")


if __name__ == "__main__":
    main()
