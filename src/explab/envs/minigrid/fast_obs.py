"""A faster MiniGrid symbolic observation, bit-identical to ``MiniGridEnv.gen_obs``.

Upstream ``gen_obs`` builds the agent's view through ``gen_obs_grid``: a sliced ``Grid`` of
new objects, up to four ``rotate_left`` copies, ``process_vis`` and ``Grid.encode``: some
0.2 ms a call on this project's VM, nearly all of a MiniGrid step's time. Here the view is read
straight out of ``grid.grid`` (a flat list) in the agent's frame, through index tables cached
per direction, view size and grid width; visibility is ``Grid.process_vis``'s own sweep on a
flat see-behind list (memoised on it); and each visible cell is encoded with its own
``encode()``. The result (``image``, ``direction``, ``mission``) equals upstream's exactly
(tests/envs/test_fast_obs.py compares them step by step on many envs); gen_obs runs about 7x and
``env.step`` about 6x faster (benchmarks/speed/fast_obs_speed.py).

:func:`install_fast_obs` puts a :class:`FastGenObs` on the unwrapped env as its ``gen_obs``:
a plain picklable object (env snapshots pickle it along, and explab's allowlisted unpickler
admits it, a class under ``explab.envs``). Envs whose class overrides ``gen_obs``,
``gen_obs_grid`` or ``get_view_exts``, and grids that are not a plain ``Grid``, keep
upstream's code. ``gen_obs_grid`` itself is untouched (the renderers use it).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from minigrid.core.constants import DIR_TO_VEC, OBJECT_TO_IDX
from minigrid.core.grid import Grid
from minigrid.core.world_object import Wall
from minigrid.minigrid_env import MiniGridEnv

_EMPTY = bytes((OBJECT_TO_IDX["empty"], 0, 0))  # what Grid.encode writes for a visible None
_UNSEEN = bytes(3)  # an invisible cell: Grid.encode leaves the zeros
_OUTSIDE = Wall()  # Grid.slice puts a fresh Wall() on each cell outside the grid

# (direction, view size) -> (x offsets, y offsets) of the view's cells from the agent, in the
# order of the image's C layout (index i * n + j for image[i, j]).
_OFFSETS: dict[tuple[int, int], tuple[list[int], list[int]]] = {}
# (direction, view size, grid width) -> (flat offsets, min x, max x, min y, max y)
_FLAT: dict[tuple[int, int, int], tuple[list[int], int, int, int, int]] = {}
# view size -> process_vis's sweep as (cell, three cells it reveals) tuples, see _sweep.
_SWEEPS: dict[int, list[tuple[int, int, int, int]]] = {}
# The two caches below are cleared when full, so a worker's memory stays bounded.
_CACHE_MAX = 4096
# (direction, view size, grid width, height, agent x, y) -> the view's indices, -1 outside,
# for an agent whose view overlaps the grid's border.
_BORDER: dict[tuple[int, int, int, int, int, int], list[int]] = {}
# a view's see-behind flags -> its visibility mask (process_vis depends on nothing else)
_SEEN: dict[tuple[bool, ...], list[bool]] = {}


def _offsets(d: int, n: int) -> tuple[list[int], list[int]]:
    """Where each view cell lies relative to the agent, for direction ``d`` and size ``n``.

    After ``gen_obs_grid``'s ``agent_dir + 1`` left rotations the agent sits at
    ``(n // 2, n - 1)`` facing up, so view cell ``(i, j)`` is ``n - 1 - j`` cells ahead of the
    agent and ``i - n // 2`` cells to its right.
    """
    key = (d, n)
    if key not in _OFFSETS:
        dx, dy = (int(v) for v in DIR_TO_VEC[d])
        rx, ry = -dy, dx  # MiniGridEnv.right_vec
        hs = n // 2
        xs, ys = [], []
        for i in range(n):
            for j in range(n):
                ahead, right = n - 1 - j, i - hs
                xs.append(dx * ahead + rx * right)
                ys.append(dy * ahead + ry * right)
        _OFFSETS[key] = (xs, ys)
    return _OFFSETS[key]


def _flat(d: int, n: int, width: int) -> tuple[list[int], int, int, int, int]:
    """The view's offsets into ``grid.grid`` (index ``y * width + x``) and their extents."""
    key = (d, n, width)
    if key not in _FLAT:
        xs, ys = _offsets(d, n)
        _FLAT[key] = ([y * width + x for x, y in zip(xs, ys)], min(xs), max(xs), min(ys), max(ys))
    return _FLAT[key]


def _border(d: int, n: int, width: int, height: int, ax: int, ay: int) -> list[int]:
    """The view's indices into ``grid.grid`` for an agent near the border, -1 outside."""
    key = (d, n, width, height, ax, ay)
    idx = _BORDER.get(key)
    if idx is None:
        xs, ys = _offsets(d, n)
        idx = [
            (ay + oy) * width + ax + ox if 0 <= ax + ox < width and 0 <= ay + oy < height else -1
            for ox, oy in zip(xs, ys)
        ]
        if len(_BORDER) >= _CACHE_MAX:
            _BORDER.clear()
        _BORDER[key] = idx
    return idx


def _sweep(n: int) -> list[tuple[int, int, int, int]]:
    """``Grid.process_vis``'s loop order on an ``n`` x ``n`` view as flat indices.

    For each row ``j`` from the bottom: a left-to-right pass, then a right-to-left one; a
    visible cell one can see behind reveals its neighbour in the pass's direction and, above
    row 0, the cells above both. Row 0's "above" cells point at a spare slot ``n * n``.
    """
    if n not in _SWEEPS:
        spare = n * n
        steps = []
        for j in reversed(range(n)):
            for i in range(n - 1):
                k, nxt = i * n + j, (i + 1) * n + j
                steps.append((k, nxt, nxt - 1, k - 1) if j > 0 else (k, nxt, spare, spare))
            for i in reversed(range(1, n)):
                k, nxt = i * n + j, (i - 1) * n + j
                steps.append((k, nxt, nxt - 1, k - 1) if j > 0 else (k, nxt, spare, spare))
        _SWEEPS[n] = steps
    return _SWEEPS[n]


def _visible(behind: tuple[bool, ...], n: int) -> list[bool]:
    """``Grid.process_vis``'s mask (flat, plus the spare slot) for a view's see-behind flags."""
    seen = _SEEN.get(behind)
    if seen is None:
        agent = (n // 2) * n + n - 1
        seen = [False] * (n * n + 1)
        seen[agent] = True
        for k, a, b, c in _sweep(n):
            if seen[k] and behind[k]:
                seen[a] = seen[b] = seen[c] = True
        if len(_SEEN) >= _CACHE_MAX:
            _SEEN.clear()
        _SEEN[behind] = seen
    return seen


class _Bytes(dict):
    """An encoding tuple -> its three bytes, filled on first use."""

    def __missing__(self, code: tuple[int, int, int]) -> bytes:
        if len(self) >= 4096:
            self.clear()
        self[code] = value = bytes(code)
        return value


_BYTES = _Bytes()


def gen_obs(env: MiniGridEnv) -> dict[str, Any]:
    """``MiniGridEnv.gen_obs(env)``, computed without building any ``Grid``."""
    grid = env.grid
    d = env.agent_dir
    if type(grid) is not Grid or d not in (0, 1, 2, 3):
        return MiniGridEnv.gen_obs(env)  # a custom grid, or a direction upstream asserts on
    n = env.agent_view_size
    width, height = grid.width, grid.height
    ax, ay = env.agent_pos
    ax, ay = int(ax), int(ay)
    flat, x0, x1, y0, y1 = _flat(d, n, width)
    cells = grid.grid
    if 0 <= ax + x0 and ax + x1 < width and 0 <= ay + y0 and ay + y1 < height:
        base = ay * width + ax
        view = [cells[base + o] for o in flat]
    else:  # the view overlaps the border: Grid.slice fills the outside with walls
        view = [cells[i] if i >= 0 else _OUTSIDE for i in _border(d, n, width, height, ax, ay)]
    try:
        if env.see_through_walls:
            seen: list[bool] = [True] * (n * n)
        else:
            # process_vis runs on the rotated grid, which still holds the agent's own cell:
            # `if cell and not cell.see_behind(): continue`
            seen = _visible(tuple([not c or c.see_behind() for c in view]), n)
        code = _BYTES
        parts = [
            (_EMPTY if c is None else code[c.encode()]) if s else _UNSEEN
            for c, s in zip(view, seen)
        ]
        # gen_obs_grid puts what the agent carries (or nothing) on its cell, which is seen.
        carrying = env.carrying
        parts[(n // 2) * n + n - 1] = code[carrying.encode()] if carrying else _EMPTY
        image = np.frombuffer(bytearray().join(parts), dtype=np.uint8).reshape(n, n, 3)
    except (TypeError, ValueError):
        # An object whose encode() is not a hashable tuple of bytes: upstream's own code
        # gives what it gives for it.
        return MiniGridEnv.gen_obs(env)
    return {"image": image, "direction": env.agent_dir, "mission": env.mission}


class FastGenObs:
    """A picklable stand-in for an env's bound ``gen_obs``: ``env.gen_obs()`` calls it."""

    def __init__(self, env: MiniGridEnv) -> None:
        self.env = env

    def __call__(self) -> dict[str, Any]:
        return gen_obs(self.env)


def install_fast_obs(env: gym.Env) -> bool:
    """Make ``env.unwrapped.gen_obs`` the fast one; True if it is (or already was) installed.

    Leaves alone (False) anything that is not a MiniGridEnv, an env whose class overrides
    ``gen_obs``, ``gen_obs_grid`` or ``get_view_exts``, and one with its own ``gen_obs`` set.
    """
    base = env.unwrapped
    if not isinstance(base, MiniGridEnv):
        return False
    own = vars(base).get("gen_obs")
    if own is not None:
        return isinstance(own, FastGenObs) and own.env is base
    cls = type(base)
    for name in ("gen_obs", "gen_obs_grid", "get_view_exts"):
        if getattr(cls, name) is not getattr(MiniGridEnv, name):
            return False
    base.gen_obs = FastGenObs(base)
    return True
