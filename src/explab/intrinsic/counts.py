"""Pseudo-counts over SimHash codes (Tang et al. 2017, "#Exploration"), episodic and lifelong.

An observation is hashed to ``k`` bits, ``sign(A g(s))`` with ``A`` a fixed Gaussian
projection (``g`` flattens, and maps pixels to [0, 1]), so that near-identical observations
share a count where an exact count of raw observations would give each its own. Each
transition's successor is counted in its env's episodic table (emptied at that env's
episode start, which counts the episode's first observation) and in one lifelong table. The
bonus is a function of the counts *after* the visit, so a first visit earns 1:

* ``lifelong``: ``1 / sqrt(n)``;
* ``episodic``: ``1 / sqrt(n_e)``, or ``1{n_e = 1}`` with ``episodic_form=first_visit``;
* ``product`` (the default): the two multiplied.

Checked against facebookresearch/e3b (``minihack/torchbeast/src/utils.py``, ``act``, and
``src/algos/count.py``): counts there are incremented before the bonus is read
(``1 / np.sqrt(count)``), the episodic table is emptied at an episode's end, and combining
both multiplies the episodic term, taken as the indicator ``count == 1``, by the global
``1 / sqrt(n)`` (``episodic_form=first_visit``, ``mode=product`` here). Differences, and why:

* e3b counts exact keys (NetHack positions, messages, whole frames); here the key is a SimHash
  code of the observation, which works on any Box observation; ``bits=64`` is near-exact on
  MiniGrid's views, and the default 32 merges near-identical ViZDoom frames (bonus-health
  check: docs/results/bonus-health.md).
* e3b counts the observation that opens each rollout a second time (its buffer's slot 0);
  here every observation is counted once.
* e3b's episode's last observation is never scored (its env resets first); here the step that
  ends an episode is scored on its true final observation, as EC's is.

The hashed episodic count (:class:`HashedCounts`) is shared with NovelD's restriction and RIDE's
discount (:mod:`explab.intrinsic.noveld`, :mod:`explab.intrinsic.ride`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

import gymnasium as gym
import torch

from explab.config.checks import check_range
from explab.core.rollout import Transitions
from explab.intrinsic.base import IntrinsicReward, opening_steps

MAX_BITS = 64  # codes are packed into one int64


@dataclass
class CountsConfig:
    """The ``intrinsic.counts.`` section."""

    # SimHash code length k: fewer bits merge more observations into one count (at most 64).
    # 32 passes the bonus-health check on MiniGrid's views and on ViZDoom's frames, where 64
    # counts nearly every frame once (novel/familiar 1.87 < 2) and 8 merges MiniGrid's rooms.
    bits: int = 32
    # Which counts the bonus reads: product (episodic x lifelong), episodic or lifelong.
    mode: Literal["product", "episodic", "lifelong"] = "product"
    # How the episodic count enters: inverse_sqrt, 1/sqrt(n_e); first_visit, 1 if n_e = 1
    # else 0 (e3b's count.py and NovelD's restriction).
    episodic_form: Literal["inverse_sqrt", "first_visit"] = "inverse_sqrt"

    def check(self, cfg: Any = None) -> None:
        check_bits("intrinsic.counts.bits", self.bits)


def check_bits(key: str, bits: int) -> None:
    """The one line for a SimHash length that does not fit the code's int64."""
    check_range({key: bits}, 1, MAX_BITS, hint="the SimHash code is packed into one 64-bit integer")


class SimHash:
    """``sign(A g(s))`` packed into an int64 code per observation; ``A`` is drawn from torch's
    generator when built (the run's seed) and saved, so a resume hashes alike."""

    def __init__(self, shape: tuple[int, ...], bits: int, pixels: bool) -> None:
        self.scale = 1.0 / 255.0 if pixels else 1.0
        self.projection = torch.randn(math.prod(shape), bits)
        self.weights = torch.tensor([1 << i if i < 63 else -(1 << 63) for i in range(bits)],
                                    dtype=torch.long)

    def codes(self, obs: torch.Tensor) -> torch.Tensor:
        """``[B]`` int64 codes of ``[B, ...]`` observations."""
        x = obs.reshape(len(obs), -1).float().cpu() * self.scale
        bits = (x @ self.projection > 0).long()
        return (bits * self.weights).sum(1)

    def state_dict(self) -> dict[str, Any]:
        return {"projection": self.projection.clone()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.projection = state["projection"].clone()


class VisitCounts:
    """A code -> visits table; saved as two tensors (a checkpoint holds only tensors)."""

    def __init__(self) -> None:
        self.table: dict[int, int] = {}

    def visit(self, code: int) -> int:
        """Count one visit; returns the count including it."""
        n = self.table.get(code, 0) + 1
        self.table[code] = n
        return n

    def __len__(self) -> int:
        return len(self.table)

    def state_dict(self) -> dict[str, torch.Tensor]:
        return {"codes": torch.tensor(list(self.table), dtype=torch.long),
                "counts": torch.tensor(list(self.table.values()), dtype=torch.long)}

    def load_state_dict(self, state: dict[str, torch.Tensor]) -> None:
        self.table = dict(zip(state["codes"].tolist(), state["counts"].tolist()))


class EpisodicCounts:
    """One :class:`VisitCounts` per env, emptied where that env's episode starts.

    An env opens an episode at its first scored step too (``begun``), so the first
    observation of every episode is counted, and returning to it counts 2."""

    def __init__(self, num_envs: int) -> None:
        self.envs = [VisitCounts() for _ in range(num_envs)]
        self.begun = torch.zeros(num_envs, dtype=torch.bool)

    def count(self, batch: Transitions, first: torch.Tensor, succ: torch.Tensor,
              lifelong: VisitCounts | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """Visit the successors' codes ``succ`` ``[T, N]`` in time order, each episode's first
        observation's code (``first``, ``[T, N]``, read where an episode opens) before it;
        ``lifelong`` counts the same visits. Returns episodic and lifelong counts after each
        successor's visit (the lifelong ones 0 without a table)."""
        T, N = succ.shape
        opens = opening_steps(batch, self.begun)
        self.begun[:] = True
        n_ep = torch.zeros(T, N, dtype=torch.long)
        n_life = torch.zeros(T, N, dtype=torch.long)
        first_l, succ_l, opens_l = first.tolist(), succ.tolist(), opens.tolist()
        for t in range(T):
            for i in range(N):
                table = self.envs[i]
                if opens_l[t][i]:
                    table.table.clear()
                    table.visit(first_l[t][i])
                    if lifelong is not None:
                        lifelong.visit(first_l[t][i])
                code = succ_l[t][i]
                n_ep[t, i] = table.visit(code)
                if lifelong is not None:
                    n_life[t, i] = lifelong.visit(code)
        return n_ep, n_life

    def state_dict(self) -> dict[str, Any]:
        return {"envs": [c.state_dict() for c in self.envs], "begun": self.begun.clone()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        for c, s in zip(self.envs, state["envs"], strict=True):
            c.load_state_dict(s)
        self.begun = state["begun"].clone()


class HashedCounts:
    """SimHash codes of each transition's successor counted per env and episode, and in one
    lifelong table where asked: what counts, NovelD's restriction and RIDE's discount read."""

    def __init__(self, shape: tuple[int, ...], bits: int, pixels: bool, num_envs: int,
                 lifelong: bool = False) -> None:
        self.hasher = SimHash(shape, bits, pixels)
        self.episodes = EpisodicCounts(num_envs)
        self.lifelong = VisitCounts() if lifelong else None

    def visit(self, batch: Transitions) -> tuple[torch.Tensor, torch.Tensor]:
        """Episodic and lifelong counts ``[T, N]`` after each successor's visit (lifelong: 0
        without a table)."""
        T, N = batch.num_steps, batch.num_envs
        first = self.hasher.codes(batch.obs.reshape(T * N, *batch.obs.shape[2:])).view(T, N)
        succ = self.hasher.codes(batch.gather_next(torch.arange(len(batch)))).view(T, N)
        return self.episodes.count(batch, first, succ, self.lifelong)

    def state_dict(self) -> dict[str, Any]:
        out = {"hash": self.hasher.state_dict(), "episodes": self.episodes.state_dict()}
        if self.lifelong is not None:
            out["lifelong"] = self.lifelong.state_dict()
        return out

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.hasher.load_state_dict(state["hash"])
        self.episodes.load_state_dict(state["episodes"])
        if self.lifelong is not None:
            self.lifelong.load_state_dict(state["lifelong"])


class Counts(IntrinsicReward):
    name = "counts"
    config_class = CountsConfig
    description = "pseudo-counts of SimHash codes (Tang et al. 2017): episodic x lifelong 1/sqrt(n)"

    def __init__(
        self, obs_space: gym.Space, action_space: gym.Space, num_envs: int, cfg: CountsConfig,
        pixels: bool = False, device: str | torch.device = "cpu",
    ) -> None:
        super().__init__(obs_space, action_space, num_envs, cfg, pixels, device)
        cfg.check()
        self.counts = HashedCounts(tuple(obs_space.shape), cfg.bits, pixels, num_envs,
                                   lifelong=cfg.mode != "episodic")

    @property
    def warm_keys(self) -> tuple[str, ...]:  # type: ignore[override]
        """The projection and the lifelong table, where there is one: a warm start keeps what
        was visited, not what this episode saw."""
        return ("hash",) if self.counts.lifelong is None else ("hash", "lifelong")

    @property
    def episodic(self) -> bool:  # type: ignore[override]
        """An episodic count makes the return episodic; lifelong counts alone do not."""
        return self.cfg.mode != "lifelong"

    @torch.no_grad()
    def compute(self, batch: Transitions) -> torch.Tensor:
        """Counts move on as they score (an episodic memory does): ``update`` trains nothing."""
        n_ep, n_life = self.counts.visit(batch)
        if self.cfg.episodic_form == "first_visit":
            episodic = (n_ep == 1).float()
        else:
            episodic = n_ep.float().rsqrt()
        mode = self.cfg.mode
        if mode == "episodic":
            bonus = episodic
        else:
            bonus = n_life.float().rsqrt() * (1.0 if mode == "lifelong" else episodic)
        return bonus.to(batch.obs.device)

    def update(self, batch: Transitions) -> dict[str, float]:
        lifelong = self.counts.lifelong
        return {} if lifelong is None else {"counts/codes": float(len(lifelong))}

    def state_dict(self) -> dict[str, Any]:
        return self.counts.state_dict()

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.counts.load_state_dict(state)
