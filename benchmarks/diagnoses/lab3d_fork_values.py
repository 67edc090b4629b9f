"""What a trained Stairway to Melon agent's critic thinks each route is worth, at the fork.

    PYTHONPATH=src python benchmarks/diagnoses/lab3d_fork_values.py RUN [RUN ...] [--episodes 5]

A diagnosis for issue 44's ladder: if an agent learns the melon with the apples taken away
and not with them, the apples distract it, and its critic should say so at the spawn, where
the two routes part. From each run's latest checkpoint, per episode: the agent is spawned,
turned in place (its own LSTM state carried, one look action a step) until it faces the
stairs' route or the apples' route, and the critic's V there is read, with the policy's
probability of moving forward; then the agent's own episodes give its return, its apples,
how often it reached the melon and the share of each action it took. Reads the checkpoints kept in the run directories (the
ladder's archive keeps none).
"""

from __future__ import annotations

import argparse
import math

import numpy as np
import torch

from explab.envs import get_suite
from explab.envs.lab3d.env import MOVES
from explab.training.loading import load

#: the angle (degrees, 0 east, 90 north) from the spawn down each route. dmlab: the spawn
#: faces the inner block's wall, the stairs west of it (past the lemon), the apples east.
#: v1: it faces the end of the wall between the two corridors, the stairs north-east of it
#: (past the lemon), the apples north-west.
ROUTES = {"dmlab": {"stairs": 180.0, "apples": 0.0}, "v1": {"stairs": 45.0, "apples": 135.0}}


def turns(action_set: str) -> tuple[int, int]:
    """The (look left, look right) actions of an action set."""
    if action_set == "doom4":
        return 2, 3
    moves = MOVES[action_set]
    return moves.index((0, 0, -1)), moves.index((0, 0, 1))


def forwards(action_set: str) -> list[int]:
    """The actions that move forward."""
    if action_set == "doom4":
        return [1]
    return [i for i, m in enumerate(MOVES[action_set]) if m[0] > 0]


def _step(agent, obs: np.ndarray, state, start: bool) -> tuple[float, np.ndarray, object]:
    """The critic's V and the policy's action probabilities for ``obs``, and the next state."""
    policy = agent.learner.policy
    x = torch.from_numpy(np.asarray(obs)[None, None])
    starts = torch.full((1, 1), float(start))
    with torch.inference_mode():
        feat, state = policy._features(x, starts, state)
        v, _ = policy._values(feat)
        probs = torch.softmax(policy.actor.logits(feat[0].float()), -1)[0].numpy()
    return float(v.reshape(-1)[0]), probs, state


def fork_values(run: str, episodes: int, seed: int) -> dict[str, float]:
    agent = load(run)
    cfg = agent.cfg
    env = get_suite(cfg).make_env(cfg)
    lab = cfg.lab3d
    left, right = turns(lab.action_set)
    fwd = forwards(lab.action_set)
    out: dict[str, list[float]] = {}
    try:
        for ep in range(episodes):
            for route, target in ROUTES[lab.layout].items():
                obs, _ = env.reset(seed=seed + ep)
                state = agent.learner.initial_state(1)
                v, probs, state = _step(agent, obs, state, True)
                out.setdefault("spawn V", []).append(v)
                for _ in range(40):  # turn in place to face the route
                    angle = env.game.get_game_variable(env._angle_var)
                    gap = (target - angle + 180.0) % 360.0 - 180.0
                    if abs(gap) < 8.0:
                        break
                    obs, *_ = env.step(left if gap > 0 else right)
                    v, probs, state = _step(agent, obs, state, False)
                out.setdefault(f"{route} V", []).append(v)
                out.setdefault(f"{route} P(forward)", []).append(float(probs[fwd].sum()))
            obs, _ = env.reset(seed=seed + 1000 + ep)  # then the agent's own episode
            state, start, total, done = None, np.ones(1), 0.0, False
            counts = np.zeros(env.action_space.n)
            while not done:
                action, state = agent.predict(obs, state, start)
                counts[int(action)] += 1
                obs, reward, term, trunc, info = env.step(int(action))
                total, start, done = total + reward, np.zeros(1), term or trunc
            for a, share in enumerate(counts / counts.sum()):
                out.setdefault(f"action {a} share", []).append(float(share))
            out.setdefault("return", []).append(total)
            out.setdefault("melon", []).append(float(info["is_success"]))
            out.setdefault("apples", []).append(float(info["ep_apples"]))
    finally:
        env.close()
    return {k: float(np.mean(v)) for k, v in out.items()} | {"step": float(agent.step)}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("runs", nargs="+")
    p.add_argument("--episodes", type=int, default=5)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()
    torch.set_num_threads(1)
    for run in args.runs:
        res = fork_values(run, args.episodes, args.seed)
        cells = ", ".join(f"{k} {v:.2f}" if not math.isnan(v) else f"{k} -" for k, v in res.items())
        print(f"{run}: {cells}")


if __name__ == "__main__":
    main()
