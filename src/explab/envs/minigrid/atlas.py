"""Batch rendering of MiniGrid pixels from the symbolic view with a tile atlas.

MiniGrid draws a picture one cell at a time in Python (``Grid.render`` -> ``Grid.render_tile``)
for every environment and every step. Its tile cache is keyed by the cell's symbolic code
``obj.encode() = (object, colour, state)`` plus (agent direction, highlight, tile size), so a
tile is a function of the code: minigrid itself assumes so. :class:`TileAtlas` renders every
tile that can occur once, with minigrid's own ``Grid.render_tile``, and paints a whole batch
of symbolic views with one gather, bit for bit what minigrid would have drawn.

Partial (egocentric) view, ``RGBImgPartialObsWrapper`` -- exact, nothing lost:

- The symbolic view ``obs["image"]`` is indexed ``[x, y, channel]``; the picture is ``[y, x]``.
- ``gen_obs_grid`` sets the cells the agent cannot see to ``None``; ``encode`` writes them as
  ``(0, 0, 0)`` 'unseen', and every visible cell encodes as object index >= 1 ('empty' is
  ``(1, 0, 0)``). ``get_pov_render`` highlights exactly the visible cells, so highlight is
  ``object != 0`` and an unseen cell is the blank, unhighlighted tile. (With
  ``see_through_walls`` every cell is visible and highlighted; no code is 0 then.)
- The agent is drawn at ``(view // 2, view - 1)`` facing up (``agent_dir=3``), highlighted, on
  top of the carried object, which is what the symbolic view shows in that cell (or 'empty').

Full view, ``RGBImgObsWrapper`` (``get_full_render``) vs ``FullyObsWrapper`` -- exact except
one cell:

- Highlight marks the cells in the agent's field of view; the full symbolic view does not
  carry it, but it is a function of the grid, the agent's pose (object 10 'agent', direction
  in the state channel), ``agent_view_size`` and ``see_through_walls``: :meth:`TileAtlas.
  full_highlight` reruns ``Grid.process_vis`` on the whole batch at once.
- **Limit**: ``FullyObsWrapper`` overwrites the agent's cell with the agent code, so what lies
  under the agent is lost. MiniGrid draws the agent on top of that object; the atlas draws it
  on an empty cell. The pictures differ in that one tile whenever the agent stands on a
  non-empty cell: an open door (walking through doorways), the goal or lava (the last frame of
  an episode, i.e. ``final_obs``), or a floor tile. Every other pixel is identical.

The atlas paints the symbolic view it is given. An env whose symbolic observation is stale
differs from minigrid's pixel wrappers, which render the env's current state. Such was
``BabyAI-PutNext*Carrying-v0``, whose ``reset`` handed the agent an object after computing the
observation; minigrid 3.3.0 replaced it with v1, whose reset observation is current (tested).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import VectorEnv

from explab.envs.vector import ObsVectorWrapper

N_OBJECTS = 11  # minigrid OBJECT_TO_IDX: unseen..agent
N_COLORS = 6  # COLOR_TO_IDX
N_STATES = 4  # door: open/closed/locked; agent (full view): direction 0..3
AGENT = 10
WALL = 2
DOOR = 4
GREY = 5

# minigrid DIR_TO_VEC: right, down, left, up
_DIR_VEC = np.array([(1, 0), (0, 1), (-1, 0), (0, -1)], dtype=np.int64)


def _decode(obj: int, colour: int, state: int):
    """The object minigrid would hold for a code (None for unseen, empty and agent)."""
    from minigrid.core.constants import IDX_TO_COLOR
    from minigrid.core.world_object import WorldObj

    o = WorldObj.decode(obj, colour, state)
    if o is not None:
        # decode() draws Goal and Lava in their default colours; keep the code's colour so the
        # tile (and minigrid's tile cache, which render_tile fills) matches encode().
        o.color = IDX_TO_COLOR[colour]
    return o


class TileAtlas:
    """Every tile of one size, and lookup tables from symbolic codes to tiles.

    ``tiles[k]`` is a ``(t, t, 3)`` uint8 tile; each table ``lut_*[object, colour, state]``
    gives the tile index of a cell:

    - ``lut_plain``: no highlight (full view without highlight; the agent code draws the agent
      with its direction on an empty cell).
    - ``lut_hl``: highlighted, except object 0 'unseen', the blank unhighlighted tile (what the
      partial view draws for a cell the agent cannot see).
    - ``lut_pov``: the partial view's agent cell: agent facing up, highlighted, on the carried
      object encoded there.
    """

    def __init__(self, tile_size: int = 8) -> None:
        from minigrid.core.grid import Grid

        self.tile_size = tile_size
        tiles: list[np.ndarray] = []
        index: dict[tuple, int] = {}

        def tile(obj, agent_dir: int | None, highlight: bool) -> int:
            key = (None if obj is None else obj.encode(), agent_dir, highlight)
            if key not in index:
                index[key] = len(tiles)
                img = Grid.render_tile(
                    obj, agent_dir=agent_dir, highlight=highlight, tile_size=tile_size
                )
                tiles.append(np.array(img, dtype=np.uint8, copy=True))
            return index[key]

        shape = (N_OBJECTS, N_COLORS, N_STATES)
        self.lut_plain = np.zeros(shape, dtype=np.intp)
        self.lut_hl = np.zeros(shape, dtype=np.intp)
        self.lut_pov = np.zeros(shape, dtype=np.intp)
        for o in range(N_OBJECTS):
            for c in range(N_COLORS):
                for s in range(N_STATES):
                    if o == AGENT:
                        self.lut_plain[o, c, s] = tile(None, s, False)
                        self.lut_hl[o, c, s] = tile(None, s, True)
                        self.lut_pov[o, c, s] = tile(None, 3, True)
                        continue
                    obj = _decode(o, c, s)
                    self.lut_plain[o, c, s] = tile(obj, None, False)
                    self.lut_hl[o, c, s] = tile(obj, None, o != 0)
                    self.lut_pov[o, c, s] = tile(obj, 3, True)
        self.tiles = np.stack(tiles)  # [K, t, t, 3]
        # Row r of tile k is row k * t + r: painting gathers whole tile rows into place.
        self._rows = self.tiles.reshape(len(tiles) * tile_size, tile_size * 3)
        self._r = np.arange(tile_size, dtype=np.intp)

    def __len__(self) -> int:
        return len(self.tiles)

    def paint(self, idx: np.ndarray) -> np.ndarray:
        """Tile indices ``[N, W, H]`` (x, y) -> pixels ``[N, H * t, W * t, 3]``."""
        n, w, h = idx.shape
        t = self.tile_size
        # out[n, y, r, x] = row r of tile idx[n, x, y]; one gather, already in picture order.
        rows = idx.transpose(0, 2, 1)[:, :, None, :] * t + self._r[None, None, :, None]
        return self._rows[rows].reshape(n, h * t, w * t, 3)

    @staticmethod
    def _batch(symbolic: np.ndarray) -> tuple[np.ndarray, bool]:
        s = np.asarray(symbolic)
        if s.ndim == 3:
            return s[None], True
        if s.ndim != 4 or s.shape[-1] != 3:
            raise ValueError(f"expected symbolic views [N, W, H, 3], got shape {s.shape}")
        return s, False

    def render_partial(self, symbolic: np.ndarray) -> np.ndarray:
        """Egocentric symbolic views ``[N, V, V, 3]`` (or one ``[V, V, 3]``) -> the pixels
        ``RGBImgPartialObsWrapper`` returns, ``[N, V * t, V * t, 3]`` uint8."""
        s, single = self._batch(symbolic)
        _, w, h, _ = s.shape
        idx = self.lut_hl[s[..., 0], s[..., 1], s[..., 2]]
        a = s[:, w // 2, h - 1]
        idx[:, w // 2, h - 1] = self.lut_pov[a[:, 0], a[:, 1], a[:, 2]]
        out = self.paint(idx)
        return out[0] if single else out

    @staticmethod
    def agent_pose(full: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Agent positions ``[N, 2]`` and directions ``[N]`` in full symbolic views."""
        is_agent = full[..., 0] == AGENT
        if not (is_agent.sum(axis=(1, 2)) == 1).all():
            raise ValueError("every full view must hold exactly one agent (object index 10)")
        flat = is_agent.reshape(len(full), -1).argmax(axis=1)
        pos = np.stack(np.unravel_index(flat, full.shape[1:3]), axis=1).astype(np.int64)
        n = np.arange(len(full))
        return pos, full[n, pos[:, 0], pos[:, 1], 2].astype(np.int64)

    @staticmethod
    def full_highlight(
        full: np.ndarray, agent_view_size: int = 7, see_through_walls: bool = False
    ) -> np.ndarray:
        """The cells ``get_full_render`` highlights, ``[N, W, H]`` bool: the agent's field of
        view, with ``Grid.process_vis`` occlusion, computed for the whole batch at once."""
        n_env, gw, gh, _ = full.shape
        v = agent_view_size
        pos, d = TileAtlas.agent_pose(full)
        f = _DIR_VEC[d]  # [N, 2]
        r = np.stack([-f[:, 1], f[:, 0]], axis=1)  # right_vec
        top_left = pos + f * (v - 1) - r * (v // 2)
        vi = np.arange(v)[None, :, None, None]
        vj = np.arange(v)[None, None, :, None]
        # World cell of view cell (vi, vj), as get_full_render maps it: [N, V, V, 2].
        cell = top_left[:, None, None, :] - f[:, None, None, :] * vj + r[:, None, None, :] * vi
        cx, cy = cell[..., 0], cell[..., 1]
        inside = (cx >= 0) & (cx < gw) & (cy >= 0) & (cy < gh)
        n = np.arange(n_env)[:, None, None]
        code = full[n, np.clip(cx, 0, gw - 1), np.clip(cy, 0, gh - 1)]
        obj = np.where(inside, code[..., 0], WALL)  # Grid.slice pads with walls
        state = code[..., 2]
        if see_through_walls:
            vis = np.ones((n_env, v, v), dtype=bool)
        else:
            # Walls and closed or locked doors block the view. The agent's own cell holds the
            # agent code, but whatever it stands on is see-through (it can only overlap such).
            opaque = (obj == WALL) | ((obj == DOOR) & (state != 0))
            vis = np.zeros((n_env, v, v), dtype=bool)
            vis[:, v // 2, v - 1] = True
            for j in range(v - 1, -1, -1):  # Grid.process_vis, vectorised over the batch
                for i in range(v - 1):
                    m = vis[:, i, j] & ~opaque[:, i, j]
                    vis[:, i + 1, j] |= m
                    if j > 0:
                        vis[:, i + 1, j - 1] |= m
                        vis[:, i, j - 1] |= m
                for i in range(v - 1, 0, -1):
                    m = vis[:, i, j] & ~opaque[:, i, j]
                    vis[:, i - 1, j] |= m
                    if j > 0:
                        vis[:, i - 1, j - 1] |= m
                        vis[:, i, j - 1] |= m
        hl = np.zeros((n_env, gw, gh), dtype=bool)
        k = vis & inside
        nn = np.broadcast_to(n, k.shape)
        hl[nn[k], cx[k], cy[k]] = True
        return hl

    def render_full(
        self,
        full: np.ndarray,
        agent_view_size: int = 7,
        see_through_walls: bool = False,
        highlight: bool = True,
    ) -> np.ndarray:
        """Full symbolic views ``[N, W, H, 3]`` (``FullyObsWrapper``) -> the pixels
        ``RGBImgObsWrapper`` returns, ``[N, H * t, W * t, 3]``. Pass the env's
        ``agent_view_size``, ``see_through_walls`` and ``highlight``. Exact except the agent's
        tile when it stands on a non-empty cell (see the module docstring)."""
        s, single = self._batch(full)
        o, c, st = s[..., 0], s[..., 1], s[..., 2]
        idx = self.lut_plain[o, c, st]
        if highlight:
            hl = self.full_highlight(s, agent_view_size, see_through_walls)
            idx = np.where(hl, self.lut_hl[o, c, st], idx)
        out = self.paint(idx)
        return out[0] if single else out


class AtlasPixels(ObsVectorWrapper):
    """A vector env of symbolic MiniGrid views turned into pixels, one atlas gather per step.

    Wraps a vector env whose observations are ``ImgObsWrapper`` symbolic views (``view=
    "partial"``: ``obs="symbolic"``; ``view="full"``: ``obs="full"``) and returns what the same
    env with ``RGBImgPartialObsWrapper`` / ``RGBImgObsWrapper`` would, ``obs`` and the
    same-step autoreset ``info["final_obs"]`` alike. ``call``, ``get_attr`` and ``set_attr``
    reach the sub-environments unchanged.
    """

    def __init__(self, env: VectorEnv, tile_size: int = 8, view: str = "partial") -> None:
        super().__init__(env)
        if view not in ("partial", "full"):
            raise ValueError(f"view must be 'partial' or 'full', not {view!r}")
        sym = env.single_observation_space
        if not isinstance(sym, gym.spaces.Box) or len(sym.shape) != 3 or sym.shape[2] != 3:
            raise ValueError(f"expected symbolic [W, H, 3] observations, got {sym}")
        self.view = view
        self.atlas = TileAtlas(tile_size)
        w, h = sym.shape[:2]
        self.single_observation_space = gym.spaces.Box(
            0, 255, (h * tile_size, w * tile_size, 3), np.uint8
        )
        self.observation_space = gym.vector.utils.batch_space(
            self.single_observation_space, env.num_envs
        )
        if view == "full":
            self._full_kw = {
                "agent_view_size": self._same("agent_view_size"),
                "see_through_walls": bool(self._same("see_through_walls")),
                "highlight": bool(self._same("highlight")),
            }

    def _same(self, name: str) -> Any:
        values = self.env.get_attr(name)
        if any(v != values[0] for v in values):
            raise ValueError(f"AtlasPixels(view='full') needs one {name} for all envs: {values}")
        return values[0]

    def render_batch(self, symbolic: np.ndarray) -> np.ndarray:
        if self.view == "partial":
            return self.atlas.render_partial(symbolic)
        return self.atlas.render_full(symbolic, **self._full_kw)

    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        return self.render_batch(obs), info

    def step(self, actions):
        obs, reward, terminated, truncated, info = self.env.step(actions)
        if "final_obs" in info:
            final = info["final_obs"]
            mask = info.get("_final_obs")
            mask = np.array([f is not None for f in final]) if mask is None else np.asarray(mask)
            idx = np.flatnonzero(mask)
            new = np.full(len(final), None, dtype=object)
            if len(idx):
                pixels = self.render_batch(np.stack([np.asarray(final[i]) for i in idx]))
                for k, i in enumerate(idx):
                    new[i] = pixels[k]
            info = {**info, "final_obs": new}
        return self.render_batch(obs), reward, terminated, truncated, info
