"""The travel check: does a method's bonus pay more for getting somewhere than for wandering?

The bonus-health check (:mod:`explab.experiments.health`) asks whether a bonus falls where
it has learned. A bonus can pass it and still lead a policy astray: EC's R-network, frozen
after pre-training, scored very-sparse MyWayHome's way to the armour below random walks near
the start (issue 45), and the 10M policy that climbed that bonus left the goal behind. So,
with the method trained as the health check trains it
(:func:`explab.experiments.health.fit`), one episode along a
scripted spawn-to-goal route (:mod:`explab.envs.doom.route`) and episodes of random walks of
the same length from the same spawn are scored from their first step, each by a fresh copy
of the method (a new episode: an empty memory, a fresh belief):

* the route's mean bonus per step must be above the **best** of the walks' (:data:`WALKS`
  of them): a policy follows whatever the bonus pays most for, so one random walk that out-
  scores the route is wandering the bonus prefers to travel (the median would pass a bonus
  that prefers some wandering to travel, the kind that failed EC);
* a method that estimates reachability (EC: ``pair_probability``) must tell reachable pairs
  from unreachable ones on frames it never trained on: its balanced accuracy on pairs drawn
  from the walks, as its training pairs are drawn (at most ``k`` steps apart against more
  than ``gamma * k``), at least ``min_accuracy``.

Bonuses are measured from the method's ``bonus_floor``, as the health check's are.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from explab.experiments.health import Stream
from explab.intrinsic.base import Bonus, IntrinsicReward
from explab.intrinsic.reachability import balanced_accuracy, sample_pairs

#: random walks beside the route
WALKS = 15
#: EC's lowest held-out balanced accuracy, set from measurement (docs/results/bonus-health.md):
#: the archived 10M run's R-network (0.6M pre-training steps), which ranks wandering above
#: the route, reaches 0.847 on the spawn walks' pairs, and this world's small pre-training
#: 0.66-0.70; 0.9 asks for a third fewer errors than the archived one makes. No R-network
#: that passes has been measured yet (issue 45, item 1): revisit the bar with the first one.
MIN_ACCURACY = 0.9
#: pairs drawn per walk (as many positives as negatives) for the accuracy
PAIRS_PER_WALK = 128
#: the R-network of the 10M very-sparse EC run that got 0 % (issue 45), frozen after its
#: 0.6M-step pre-training: the EC the check must fail
ARCHIVED_EC = Path(__file__).resolve().parents[3] / "docs/results/runs-full/vizdoom/very_sparse/ec/seed_0/checkpoint.pt"


@dataclass
class Course:
    """The route and the walks beside it, as streams of one episode per column."""

    route: Stream  # one column
    walks: Stream  # WALKS columns, each as long as the route

    @property
    def steps(self) -> int:
        return self.route.steps


@dataclass
class Travel:
    """What the travel check measured of one method, and whether it passes."""

    method: str
    route: float  # mean bonus per step along the route, from the method's floor
    walks: list[float]  # each walk's
    accuracy: float = math.nan  # held-out balanced pair accuracy (reachability methods)
    problems: list[str] = field(default_factory=list)

    @property
    def walk_best(self) -> float:
        return max(self.walks)

    @property
    def walk_median(self) -> float:
        return float(np.median(self.walks))

    @property
    def passed(self) -> bool:
        return not self.problems


def doom_course(walks: int = WALKS, seed: int = 0) -> Course:
    """Very-sparse MyWayHome: the scripted route and ``walks`` uniform random walks (the 4
    actions, as the health check's streams) of its length, all from the spawn."""
    from explab.envs.doom.env import VizDoomEnv
    from explab.envs.doom.route import drive

    env = VizDoomEnv("MyWayHome-VerySparse", max_episode_steps=10**9)
    try:
        route = drive(env, seed=seed)
        if not route.reached:
            raise RuntimeError("the scripted route no longer reaches the armour")
        rng = np.random.default_rng(seed)
        T = route.steps
        actions = rng.integers(0, env.action_space.n, size=(T, walks))
        obs = np.zeros((T + 1, walks, *route.obs.shape[1:]), np.uint8)
        for n in range(walks):
            obs[0, n], _ = env.reset(seed=int(rng.integers(2**31 - 1)))
            for t in range(T):
                obs[t + 1, n], *_ = env.step(int(actions[t, n]))
    finally:
        env.close()
    return Course(Stream(route.obs[:, None], route.actions[:, None]), Stream(obs, actions))


def episode_bonus(method: IntrinsicReward, stream: Stream) -> list[float]:
    """Each column's mean bonus per step as one episode from its first step, scored in
    groups of the method's env count by a fresh copy of it."""
    N = method.num_envs
    cols = stream.obs.shape[1]
    out: list[float] = []
    for c0 in range(0, cols, N):
        take = np.arange(c0, c0 + N).clip(max=cols - 1)  # the last group padded with its last column
        group = Stream(stream.obs[:, take], stream.actions[:, take])
        batch = group.batches(group.steps)[0]
        raw = copy.deepcopy(method).compute(batch)
        bonus = raw if isinstance(raw, Bonus) else Bonus(raw)
        values = bonus.values.float() - method.bonus_floor
        valid = torch.ones_like(values, dtype=torch.bool) if bonus.valid is None else bonus.valid.bool()
        for i in range(min(N, cols - c0)):
            out.append(float(values[:, i][valid[:, i]].mean()))
    return out


def pair_accuracy(method: Any, stream: Stream, pairs: int = PAIRS_PER_WALK, seed: int = 0) -> float:
    """Balanced accuracy of ``method.pair_probability`` on ``pairs`` positive and as many
    negative pairs from each column of ``stream`` (drawn with the method's ``k`` and
    ``gamma``)."""
    rng = np.random.default_rng(seed)
    x1, x2, y = [], [], []
    for n in range(stream.obs.shape[1]):
        i, j, label = sample_pairs(stream.obs.shape[0], method.cfg.k, method.cfg.gamma, pairs, rng)
        x1.append(stream.obs[i, n])
        x2.append(stream.obs[j, n])
        y.append(label)
    prob = method.pair_probability(torch.from_numpy(np.concatenate(x1)), torch.from_numpy(np.concatenate(x2)))
    return balanced_accuracy(prob, torch.from_numpy(np.concatenate(y)))


def check_travel(method: IntrinsicReward, course: Course, name: str | None = None,
                 min_accuracy: float = MIN_ACCURACY) -> Travel:
    """Score ``method`` (trained: :func:`~explab.experiments.health.fit`) on ``course`` and judge it."""
    travel = Travel(name or method.name, episode_bonus(method, course.route)[0],
                    episode_bonus(method, course.walks))
    if not travel.route > travel.walk_best:
        travel.problems.append(
            f"the route's bonus ({travel.route:.4g} a step) is not above every random walk's "
            f"(best {travel.walk_best:.4g}, median {travel.walk_median:.4g})")
    if hasattr(method, "pair_probability"):
        travel.accuracy = pair_accuracy(method, course.walks)
        if not travel.accuracy >= min_accuracy:
            travel.problems.append(
                f"its held-out pair accuracy is {travel.accuracy:.3f}, below {min_accuracy}")
    return travel


def load_weights(method: IntrinsicReward, checkpoint: str | Path) -> None:
    """The bonus model's weights (its ``warm_keys``) from a run's checkpoint; the rest of
    its state (memory, optimiser, pairs) stays fresh."""
    from explab.training.checkpoint import load_checkpoint

    saved = load_checkpoint(checkpoint)["intrinsic"]
    method.load_state_dict({**method.state_dict(), **{k: saved[k] for k in method.warm_keys or ()}})
