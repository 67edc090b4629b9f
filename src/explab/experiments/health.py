"""The bonus-health check: does a method's bonus fall where it has learned and stay high
where it has not?

Every method in :data:`~explab.registry.METHODS` gets the same check, so a bonus added later
is checked without anyone writing a test for it. The method trains on a stream of
random-policy steps from one part of a world (*familiar*). It is then scored on probe
episodes that begin in the familiar part and continue either there (held-out steps it never
trained on) or in a part it never saw (*novel*), with no episode boundary at the join. The
bonus of the continuation is what counts:

* it has **fallen**: the familiar continuation's bonus after training is below
  ``1 - min_drop`` of its value before training;
* it **discriminates**: novel over familiar, after training, is at least ``min_ratio``;
* it **learned** to: that ratio has risen with training (a bonus whose novel/familiar ratio
  falls as it trains is learning to predict the average, not the familiar);
* the method's own **floors** hold: each metric in the method's ``health_floors`` (SGEM's
  KL, so that a collapsed posterior fails) is at least its floor after the last update.

Stitched probes serve episodic and non-episodic bonuses alike: RND, ICM and SGEM have never
trained on the novel frames; Episodic Curiosity's memory holds only familiar ones when the
novel ones arrive. Bonuses are measured from the method's ``bonus_floor`` (0 for a
prediction error; EC's ``alpha * (beta - 1)``), so that ratios mean the same for all. "Before training" is after the warm-up that only fits a normaliser (RND's
and SGEM's whitening) and before any warm-up that learns (EC's pre-training, which
``warmup_counts``).

The thresholds of each world are set from measurements written down beside them
(:data:`WORLDS`; ``benchmarks/diagnoses/bonus_health.py`` measures the ViZDoom table).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from explab.core.precision import Precision
from explab.core.rollout import Transitions
from explab.intrinsic.base import Bonus, IntrinsicReward


@dataclass
class Stream:
    """Consecutive random-policy steps of ``N`` envs: ``obs`` ``[T + 1, N, ...]``, ``actions``
    ``[T, N]`` (``actions[t]`` taken at ``obs[t]``); one long episode per env."""

    obs: np.ndarray
    actions: np.ndarray

    @property
    def steps(self) -> int:
        return len(self.actions)

    def part(self, start: int, stop: int) -> Stream:
        return Stream(self.obs[start:stop + 1], self.actions[start:stop])

    def batches(self, num_steps: int) -> list[Transitions]:
        """Rollouts of ``num_steps`` (the first opens every env's episode), as a trainer cuts
        them."""
        out = []
        for s in range(0, self.steps - num_steps + 1, num_steps):
            starts = torch.zeros(num_steps, self.obs.shape[1])
            if s == 0:
                starts[0] = 1.0
            out.append(_transitions(self.obs[s:s + num_steps + 1], self.actions[s:s + num_steps], starts))
        return out


def _transitions(obs: np.ndarray, actions: np.ndarray, starts: torch.Tensor) -> Transitions:
    o = torch.from_numpy(np.ascontiguousarray(obs))
    return Transitions.from_next_obs(
        o[:-1], o[1:], actions=torch.from_numpy(np.ascontiguousarray(actions)),
        episode_starts=starts, dones=torch.zeros(starts.shape))


def stitch(head: Stream, tail: Stream) -> tuple[Transitions, int]:
    """One probe rollout: ``head``'s steps, then ``tail``'s, as one episode per env; and the
    index of the first transition whose successor is ``tail``'s."""
    obs = np.concatenate([head.obs[:-1], tail.obs])
    actions = np.concatenate([head.actions, tail.actions])
    starts = torch.zeros(len(actions), obs.shape[1])
    starts[0] = 1.0
    return _transitions(obs, actions, starts), head.steps - 1


@dataclass
class World:
    """The streams of one world and the thresholds its check uses."""

    name: str
    obs_space: gym.Space
    action_space: gym.Space
    pixels: bool
    warm: Stream  # random steps for a warm-up (normalisers, EC's pre-training)
    train: Stream  # the familiar stream the method trains on
    head: Stream  # probe episodes' familiar opening
    familiar: Stream  # held-out familiar continuation
    novel: Stream  # the continuation in the part never seen
    num_steps: int  # rollout length the method trains on
    passes: int = 3  # passes over ``train``
    min_drop: float = 0.3
    min_ratio: float = 1.5
    # per method, the ``intrinsic.`` settings this world's check builds it with (EC's
    # pre-training sized to the warm stream); a method not named gets its defaults
    settings: dict[str, dict[str, Any]] = field(default_factory=dict)
    # the ``model.`` settings of the policy whose encoder a method may read (SGEM's
    # embed=policy): the encoder the world's runs use, at its initial weights
    model: dict[str, Any] = field(default_factory=dict)

    @property
    def num_envs(self) -> int:
        return int(self.train.obs.shape[1])


@dataclass
class Health:
    """What the check measured of one method, and whether it passes."""

    method: str
    familiar_before: float
    novel_before: float
    familiar_after: float
    novel_after: float
    metrics: dict[str, float] = field(default_factory=dict)
    problems: list[str] = field(default_factory=list)
    runs: list[Health] = field(default_factory=list)  # each seed's, for a verdict over seeds

    @property
    def ratio_spread(self) -> tuple[float, float]:
        """Lowest and highest novel/familiar after training over the seeds (or this run's)."""
        ratios = [h.ratio_after for h in self.runs] or [self.ratio_after]
        return min(ratios), max(ratios)

    @property
    def ratio_before(self) -> float:
        return _ratio(self.novel_before, self.familiar_before)

    @property
    def ratio_after(self) -> float:
        return _ratio(self.novel_after, self.familiar_after)

    @property
    def drop(self) -> float:
        """Fraction of the familiar bonus training removed."""
        if self.familiar_before <= 0:
            return math.nan
        return 1.0 - self.familiar_after / self.familiar_before

    @property
    def passed(self) -> bool:
        return not self.problems

    def row(self) -> dict[str, Any]:
        return {"method": self.method, "familiar_before": self.familiar_before,
                "familiar_after": self.familiar_after, "drop": self.drop,
                "ratio_before": self.ratio_before, "ratio_after": self.ratio_after,
                "ratio_min": self.ratio_spread[0], "ratio_max": self.ratio_spread[1],
                **self.metrics, "passed": self.passed, "problems": "; ".join(self.problems)}


def _ratio(a: float, b: float) -> float:
    """``a / b`` for bonuses measured from the method's floor (both >= 0)."""
    return a / b if b > 0 else (math.inf if a > 0 else math.nan)


def probe_bonus(method: IntrinsicReward, head: Stream, tail: Stream) -> float:
    """Mean bonus of ``tail``'s transitions after ``head``'s, scored by a copy of the method
    (scoring moves an episodic memory on; the method itself is left as it was)."""
    batch, first = stitch(head, tail)
    out = copy.deepcopy(method).compute(batch)
    bonus = out if isinstance(out, Bonus) else Bonus(out)
    values = bonus.values[first:].float() - method.bonus_floor
    if bonus.valid is not None:
        valid = bonus.valid[first:].bool()
        values = values[valid]
    return float(values.mean()) if values.numel() else math.nan


def check_health(method: IntrinsicReward, world: World, name: str | None = None) -> Health:
    """Train ``method`` (freshly built for ``world``) on the familiar stream and judge it."""
    name = name or method.name
    learns_in_warmup = bool(method.needs_warmup and method.warmup_counts)
    if method.needs_warmup and not learns_in_warmup:
        warm_up(method, world)
    fam0 = probe_bonus(method, world.head, world.familiar)
    nov0 = probe_bonus(method, world.head, world.novel)
    if learns_in_warmup:
        warm_up(method, world)
    metrics = train_passes(method, world)
    health = Health(name, fam0, nov0, probe_bonus(method, world.head, world.familiar),
                    probe_bonus(method, world.head, world.novel), metrics)
    if not health.familiar_after < (1.0 - world.min_drop) * fam0:
        health.problems.append(
            f"the familiar bonus did not fall by {world.min_drop:.0%} "
            f"({fam0:.4g} -> {health.familiar_after:.4g})")
    if not health.ratio_after >= world.min_ratio:
        health.problems.append(
            f"novel/familiar is {health.ratio_after:.3g} after training, below {world.min_ratio}")
    if not health.ratio_after >= health.ratio_before:
        health.problems.append(
            f"novel/familiar fell with training ({health.ratio_before:.3g} -> {health.ratio_after:.3g})")
    for key, floor in getattr(method, "health_floors", {}).items():
        value = metrics.get(key, math.nan)
        if not value >= floor:
            health.problems.append(f"{key} is {value:.3g}, below its floor {floor} (collapsed)")
    return health


def train_passes(method: IntrinsicReward, world: World) -> dict[str, float]:
    """``world.passes`` over the familiar stream in rollouts; the last update's metrics."""
    metrics: dict[str, float] = {}
    for _ in range(world.passes):
        for batch in world.train.batches(world.num_steps):
            metrics.update(method.score(batch)[1])
    return metrics


def fit(method: IntrinsicReward, world: World) -> dict[str, float]:
    """Train ``method`` as :func:`check_health` does, without its probes: the warm-up,
    then the passes (the model the travel check scores)."""
    if method.needs_warmup:
        warm_up(method, world)
    return train_passes(method, world)


def warm_up(method: IntrinsicReward, world: World) -> None:
    """Hand the warm stream over in chunks, as the trainer's warm-up does."""
    obs = torch.from_numpy(world.warm.obs[1:])  # the observation after each step
    starts = torch.zeros(obs.shape[:2])
    starts[0] = 1.0
    chunk = max(1, world.num_steps)
    for s in range(0, len(obs), chunk):
        method.warmup_rollout(obs[s:s + chunk], starts[s:s + chunk])


def build_method(world: World, method: str, intrinsic: dict[str, Any] | None = None,
                 seed: int = 0, precision: str = "fp32") -> IntrinsicReward:
    """``method`` as a run would build it for ``world``'s envs: the ``intrinsic.`` section's
    defaults, then the world's settings for it, then ``intrinsic`` (a preset's section);
    its passes in ``precision`` (a run's ``precision=``)."""
    from explab.config import build_config
    from explab.intrinsic import make_intrinsic

    section = _deep_update(copy.deepcopy(world.settings.get(method, {})), intrinsic or {})
    cfg = build_config({"env": {"num_envs": world.num_envs}, "model": dict(world.model),
                        "intrinsic": {**section, "method": method}})
    torch.manual_seed(seed)
    made = make_intrinsic(method, world.obs_space, world.action_space, world.num_envs,
                          cfg.intrinsic, pixels=world.pixels)
    assert made is not None
    made.amp = Precision(precision)
    # a fresh policy's encoder for a method that reads one (SGEM's embed=policy): the check
    # has no policy, so its features stay those of the agent at its start
    from explab.nets import build_encoder

    made.share_encoder(build_encoder(cfg.model.encoder, tuple(world.obs_space.shape), cfg.model.hidden,
                                     world.pixels))
    return made


def _deep_update(base: dict[str, Any], update: dict[str, Any]) -> dict[str, Any]:
    for k, v in update.items():
        base[k] = _deep_update(base.get(k, {}), v) if isinstance(v, dict) else v
    return base


#: method seeds a verdict is taken over: one seed's verdict is a draw, and a method near a
#: threshold (EC on FourRooms: novel/familiar 1.04-1.81 over five seeds) passes or fails with
#: any change of arithmetic, the thread count included; over three, its weakness shows at 1
#: and 2 threads alike
SEEDS = (0, 1, 2)


def check_seeds(world: World, method: str, intrinsic: dict[str, Any] | None = None,
                seeds: Sequence[int] = SEEDS, precision: str = "fp32", name: str | None = None) -> Health:
    """The check of ``method`` built afresh at each of ``seeds``: it passes only if every seed
    does. The figures are the seeds' medians, ``runs`` holds each seed's, and each problem
    names the seed it came from."""
    if not seeds:
        raise ValueError("check_seeds needs at least one seed")
    name = name or method
    runs = [check_health(build_method(world, method, intrinsic, s, precision), world, name) for s in seeds]

    def median(key: str) -> float:
        return float(np.median([getattr(h, key) for h in runs]))

    metrics = {k: float(np.median([h.metrics.get(k, math.nan) for h in runs])) for k in runs[0].metrics}
    problems = [f"seed {s}: {p}" for s, h in zip(seeds, runs) for p in h.problems]
    return Health(name, median("familiar_before"), median("novel_before"), median("familiar_after"),
                  median("novel_after"), metrics, problems, runs=runs)


def check_registered(world: World, methods: Sequence[str] | None = None,
                     settings: dict[str, dict[str, Any]] | None = None,
                     seeds: Sequence[int] = SEEDS, precision: str = "fp32") -> list[Health]:
    """The check for every registered method (or those named) over ``seeds``, each with the
    world's settings and then ``settings[label]``; a label ``name:variant`` builds ``name``."""
    from explab.registry import METHODS

    labels = list(methods) if methods is not None else sorted(METHODS)
    return [check_seeds(world, label.split(":", 1)[0], (settings or {}).get(label), seeds, precision, label)
            for label in labels]


# -- a fast world: MiniGrid FourRooms -----------------------------------------------------

#: FourRooms' rooms (inclusive cell boxes) for a fixed layout: the start's and the far one's.
FOURROOMS_FAMILIAR = ((1, 1), (8, 8))
FOURROOMS_NOVEL = ((10, 10), (17, 17))


def minigrid_stream(num_envs: int, steps: int, room: tuple[tuple[int, int], tuple[int, int]],
                    seed: int, floor: str | None = None, env_id: str = "MiniGrid-FourRooms-v0",
                    layout_seed: int = 0) -> Stream:
    """Random walks of MiniGrid's symbolic 7x7 view, each env's agent dropped into ``room``
    (and dropped there again if it leaves it or ends an episode). ``floor`` tiles the room's
    free cells in that colour and scatters balls of it (a fifth of the cells), so that the
    room looks and moves like no other (FourRooms' rooms are otherwise alike, wall for wall,
    and ICM's features learn to ignore a colour that changes no action's outcome)."""
    from minigrid.core.world_object import Ball, Floor

    from explab.envs.minigrid.env import make_minigrid

    rng = np.random.default_rng(seed)
    (x0, y0), (x1, y1) = room
    obs = np.zeros((steps + 1, num_envs, 7, 7, 3), np.uint8)
    actions = rng.integers(0, 3, size=(steps, num_envs))  # left, right, forward
    for n in range(num_envs):
        env = make_minigrid(env_id, obs="symbolic", layout_seed=layout_seed, max_episode_steps=10**9)
        env.reset()
        base = env.unwrapped
        if floor is not None:  # coloured floor, and balls to walk into: seen and felt
            for x in range(x0, x1 + 1):
                for y in range(y0, y1 + 1):
                    if base.grid.get(x, y) is None:
                        base.grid.set(x, y, Ball(floor) if (x + 2 * y) % 5 == 0 else Floor(floor))

        def drop(base: Any = base) -> np.ndarray:
            while True:
                pos = (int(rng.integers(x0, x1 + 1)), int(rng.integers(y0, y1 + 1)))
                cell = base.grid.get(*pos)
                if cell is None or cell.type == "floor":
                    base.agent_pos, base.agent_dir = np.array(pos), int(rng.integers(4))
                    return base.gen_obs()["image"]

        obs[0, n] = drop()
        for t in range(steps):
            o, _, terminated, truncated, _ = env.step(int(actions[t, n]))
            x, y = base.agent_pos
            if terminated or truncated or not (x0 <= x <= x1 and y0 <= y <= y1):
                o = drop()
            obs[t + 1, n] = o
        env.close()
    return Stream(obs, actions)


def minigrid_world(num_envs: int = 8, steps: int = 384, seed: int = 0) -> World:
    """FourRooms with a fixed layout: familiar, the top-left room; novel, the bottom-right
    (purple floor, balls).

    Thresholds from ``benchmarks/diagnoses/bonus_health.py --world minigrid`` at seeds 0-2 (see
    docs/results/bonus-health.md): after training, novel/familiar is 35-60 for RND, 3.9-8.9
    for ICM, 4.8-5.2 for SGEM and 1.0-1.2 for EC (which passes at seed 0 only); the first
    SGEM's falls with training, 2.76 -> 2.28."""

    def stream(steps: int, seed: int, novel: bool) -> Stream:
        if novel:
            return minigrid_stream(num_envs, steps, FOURROOMS_NOVEL, seed, floor="purple")
        return minigrid_stream(num_envs, steps, FOURROOMS_FAMILIAR, seed)

    return _world(
        "minigrid-fourrooms", gym.spaces.Box(0, 255, (7, 7, 3), np.uint8), gym.spaces.Discrete(7),
        False, stream, warm=256, train=steps, probe=48, seed=seed, num_steps=32, passes=3,
        min_drop=0.3, min_ratio=1.2,
        settings={
            # EC pre-trains on the warm stream: 2k steps (the runs' 600k are out of a test's
            # reach), every step a pair, seen 20 times, at a higher rate
            "ec": {"ec": {"pretrain_steps": 256 * num_envs, "pairs_per_step": 1.0, "epochs": 20.0,
                          "lr": 1e-3}},
            # ICM with the reference's gradients, as the ViZDoom runs use it: with detached
            # features (the default) its ratio here falls with training, 2.33 -> 1.54
            "icm": {"icm": {"forward_trains_encoder": True}},
        })


def _world(name: str, obs_space: gym.Space, action_space: gym.Space, pixels: bool,
           stream: Any, warm: int, train: int, probe: int, seed: int, **kw: Any) -> World:
    """A world from ``stream(steps, seed, novel)``: each stream from a seed of its own."""
    return World(name=name, obs_space=obs_space, action_space=action_space, pixels=pixels,
                 warm=stream(warm, seed + 1, False), train=stream(train, seed, False),
                 head=stream(probe, seed + 2, False), familiar=stream(probe, seed + 3, False),
                 novel=stream(probe, seed + 4, True), **kw)


# -- the paper's world: ViZDoom MyWayHome, very sparse ------------------------------------

#: MapSpot TIDs: the very-sparse start's room and its neighbour (familiar), and the two
#: spots beside the armour's room (novel), 590 and 290/182 map units from the goal.
DOOM_FAMILIAR_SPOTS = (15, 14)
DOOM_NOVEL_SPOTS = (25, 26)


def vizdoom_stream(num_envs: int, steps: int, spots: Sequence[int], seed: int,
                   obs_size: int = 42) -> Stream:
    """Random walks of very-sparse MyWayHome's 42x42 frames (action repeat 4), each env's
    player warped to one of ``spots`` at its start (and again after the armour ends an
    episode, or the time limit)."""
    from explab.envs.doom.env import VizDoomEnv
    from explab.envs.doom.udmf import map_geometry

    rng = np.random.default_rng(seed)
    where = map_geometry().spots
    obs = np.zeros((steps + 1, num_envs, obs_size, obs_size, 1), np.uint8)
    actions = rng.integers(0, 4, size=(steps, num_envs))
    for n in range(num_envs):
        env = VizDoomEnv("MyWayHome-VerySparse", obs_size=obs_size, max_episode_steps=10**9, cheats=True)

        def start(env: Any = env) -> np.ndarray:
            env.reset(seed=int(rng.integers(2**31 - 1)))
            x, y = where[int(spots[int(rng.integers(len(spots)))])]
            env.game.send_game_command(f"warp {x} {y}")
            o, *_ = env.step(0)  # the warp lands on the next tic
            return o

        try:
            obs[0, n] = start()
            for t in range(steps):
                o, _, terminated, truncated, _ = env.step(int(actions[t, n]))
                obs[t + 1, n] = start() if terminated or truncated else o
        finally:
            env.close()
    return Stream(obs, actions)


def vizdoom_world(num_envs: int = 16, steps: int = 1000, probe: int = 60, seed: int = 0,
                  passes: int = 5, settings: dict[str, dict[str, Any]] | None = None,
                  warm: int = 250) -> World:
    """Familiar: the very-sparse start rooms; novel: the rooms beside the armour.

    ``min_ratio`` 2 from ``benchmarks/diagnoses/bonus_health.py`` (docs/results/bonus-health.md): after
    5 passes over 16k frames novel/familiar is 13 for RND, 11 for the fixed SGEM and 3.2 for
    ICM (Pathak's settings); the first SGEM's is 2.1, but its KL has collapsed to 1.5 nats,
    below SGEM's floor; EC's is 0.96 after this short pre-training."""

    def stream(steps: int, seed: int, novel: bool) -> Stream:
        return vizdoom_stream(num_envs, steps, DOOM_NOVEL_SPOTS if novel else DOOM_FAMILIAR_SPOTS, seed)

    ec = {"ec": {"pretrain_steps": warm * num_envs, "pairs_per_step": 1.0, "epochs": 20.0, "lr": 1e-3}}
    return _world("vizdoom-very-sparse", gym.spaces.Box(0, 255, (42, 42, 1), np.uint8),
                  gym.spaces.Discrete(4), True, stream, warm=warm, train=steps, probe=probe,
                  seed=seed, num_steps=20, passes=passes, min_drop=0.3, min_ratio=2.0,
                  settings=_deep_update({"ec": ec}, copy.deepcopy(settings or {})),
                  model={"encoder": "universe", "hidden": []})


def doom_settings() -> dict[str, dict[str, Any]]:
    """Each method's ``intrinsic.`` section as the ViZDoom study runs it (EC's pre-training
    sized by the world; the scaling keys do not matter to a raw bonus)."""
    from explab.experiments.presets import DOOM_METHODS
    from explab.registry import METHODS, load_components

    load_components()
    out = {}
    for name, frag in DOOM_METHODS.items():
        section = copy.deepcopy(frag.get("intrinsic", {}))
        section.pop("method", None)
        if name == "ec":
            section.get("ec", {}).pop("pretrain_fraction", None)
        if section and name in METHODS:
            out[name] = section
    return out
