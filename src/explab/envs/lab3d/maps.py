"""UDMF maps for ViZDoom, written from Python: the ``lab3d:`` suite's mazes and stairway.

A map is a grid of square cells, each solid or part of a sector (a floor height, a ceiling
height, flats and a light level). :func:`udmf_text` turns it into a UDMF ``TEXTMAP``: one-sided
lines (walls) between a sector's cell and a solid one, two-sided lines between cells of two
sectors (a step where their floors differ), none inside a sector; runs of edges along one
grid line with the same sectors on both sides become one line, which never leaves a vertex
inside another line (each run ends where a cell on either side changes). :func:`wad_bytes`
packs maps as ``<name>``, ``TEXTMAP``, ``ENDMAP`` lumps: ViZDoom 1.3's engine (GZDoom-based)
builds the nodes itself when a map has none, so no node builder or ACS compiler is needed.

The layouts: :func:`maze_layout` draws one of DeepMind Lab's explore mazes with ``labmaze``
(its own generator); :func:`stairway_layout` draws Stairway to Melon from the coordinates of
DeepMind Lab's ``assets/maps/src/stairway_to_melon.map`` (read, not copied: the layout is
written here as cells and heights). ``layout="v1"`` keeps explab's first drawings (a U
corridor and a straight stair; 128-unit maze cells, no sky), which the archived runs used.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field

import numpy as np

# Textures of freedoom2.wad, which ViZDoom plays on, chosen for three clearly different grays
# (light walls, a mid floor, a dark ceiling; 42 x 42 frames average about 52 +- 35, MyWayHome's
# 44 +- 30), fully lit as DeepMind Lab's levels are; darker risers show the steps.
WALL_TEXTURE = "SILVER2"
STEP_TEXTURE = "BIGBRIK1"
FLOOR_FLAT, CEILING_FLAT = "FLAT1_1", "CEIL4_2"
GOAL_FLAT = "TLITE6_1"
#: DeepMind Lab's explore mazes put wall art on 10 % of wall faces (``decalFrequency`` 0.1);
#: here a second texture, clearly unlike the wall, on each cell face with that chance
DECAL_TEXTURE = "COMPSTA1"
#: the ceiling flat that shows the sky: a panorama fixed to the world, a directional cue as
#: DeepMind Lab's skybox is
SKY_FLAT = "F_SKY1"
LAYOUTS = ("dmlab", "v1")
#: Stairway to Melon's fruit (``lab3d.fruit``): the whole level, or the rungs of issue 44's
#: ladder, which take away the apples (``lemon_melon``), then the lemon too (``melon``)
FRUITS = ("all", "lemon_melon", "melon")
PLAYER_START = 1
#: Doom thing types: what stands for DeepMind Lab's objects
APPLE, LEMON, MELON = 2014, 2015, 2018  # health bonus (+1 health), armour bonus (+1 armour), green armour
GOAL_MARKER = 2028  # a floor lamp: solid, tall, lit; the goal is reached by touching it
FLAGS = ("skill1", "skill2", "skill3", "skill4", "skill5", "single", "coop", "dm")


@dataclass(frozen=True)
class Sector:
    floor: int = 0
    ceiling: int = 128
    floor_flat: str = FLOOR_FLAT
    ceiling_flat: str = CEILING_FLAT
    light: int = 255


@dataclass(frozen=True)
class Thing:
    x: float
    y: float
    type: int
    angle: int = 0


@dataclass
class GridMap:
    """``cells[x, y]``: a sector index or -1 (solid), each cell ``unit`` map units square,
    cell (0, 0) with its lower-left corner at ``origin``. ``decals``: the unit cell faces
    (as sorted vertex pairs, in grid units) whose wall shows :data:`DECAL_TEXTURE`."""

    cells: np.ndarray
    unit: float
    sectors: list[Sector]
    things: list[Thing] = field(default_factory=list)
    origin: tuple[float, float] = (0.0, 0.0)
    decals: frozenset = frozenset()

    def centre(self, x: int, y: int) -> tuple[float, float]:
        return (self.origin[0] + (x + 0.5) * self.unit, self.origin[1] + (y + 0.5) * self.unit)

    def extent(self) -> tuple[float, float]:
        return (self.cells.shape[0] * self.unit, self.cells.shape[1] * self.unit)


def _edges(cells: np.ndarray) -> list[tuple[tuple[int, int], tuple[int, int], int, int]]:
    """Every boundary edge as (v1, v2, front sector, back sector or -1), in grid units,
    directed so that the front sector lies on its right (Doom's front side)."""
    padded = np.pad(cells, 1, constant_values=-1)
    nx, ny = cells.shape
    out = []
    # vertical grid lines x = i, between columns i - 1 and i
    for i in range(nx + 1):
        left, right = padded[i, 1:-1], padded[i + 1, 1:-1]
        for j in range(ny):
            a, b = int(left[j]), int(right[j])
            if a == b:
                continue
            if b >= 0 and (a < 0 or a > b):  # front: the right-hand cell, going up (+y)
                out.append(((i, j), (i, j + 1), b, a))
            else:  # front: the left-hand cell, going down
                out.append(((i, j + 1), (i, j), a, b))
    for j in range(ny + 1):  # horizontal grid lines y = j, between rows j - 1 and j
        below, above = padded[1:-1, j], padded[1:-1, j + 1]
        for i in range(nx):
            a, b = int(below[i]), int(above[i])
            if a == b:
                continue
            if a >= 0 and (b < 0 or b > a):  # front below: going east keeps it on the right
                out.append(((i, j), (i + 1, j), a, b))
            else:  # front above: going west
                out.append(((i + 1, j), (i, j), b, a))
    return out


def _merge(edges: list) -> list:
    """Consecutive unit edges on one grid line with the same direction, sectors and texture
    (the fifth item: a wall's), as one."""
    runs: dict[tuple, list] = {}
    for v1, v2, front, back, texture in edges:
        axis = "v" if v1[0] == v2[0] else "h"
        step = (v2[0] - v1[0], v2[1] - v1[1])
        key = (axis, v1[0] if axis == "v" else v1[1], step, front, back, texture)
        runs.setdefault(key, []).append((v1, v2))
    merged = []
    for (axis, _, step, front, back, texture), segs in runs.items():
        k = 1 if axis == "v" else 0
        segs.sort(key=lambda s: s[0][k] * (step[k] or 1))
        start, end = segs[0]
        for v1, v2 in segs[1:]:
            if v1 == end:
                end = v2
            else:
                merged.append((start, end, front, back, texture))
                start, end = v1, v2
        merged.append((start, end, front, back, texture))
    return sorted(merged)


def _block(kind: str, fields: dict[str, object]) -> str:
    body = []
    for key, value in fields.items():
        if isinstance(value, bool):
            text = "true" if value else "false"
        elif isinstance(value, str):
            text = f'"{value}"'
        elif isinstance(value, float):
            text = f"{value:.3f}"
        else:
            text = str(value)
        body.append(f"{key} = {text};")
    return f"{kind}\n{{\n" + "\n".join(body) + "\n}\n"


def udmf_text(grid: GridMap, wall: str = WALL_TEXTURE, step: str = STEP_TEXTURE) -> str:
    """The map as a UDMF TEXTMAP in the ``zdoom`` namespace."""
    def texture(v1: tuple[int, int], v2: tuple[int, int], back: int) -> str:
        return DECAL_TEXTURE if back < 0 and tuple(sorted((v1, v2))) in grid.decals else wall

    lines = _merge([(v1, v2, f, b, texture(v1, v2, b)) for v1, v2, f, b in _edges(np.asarray(grid.cells))])
    vertices: dict[tuple[int, int], int] = {}
    for v1, v2, *_ in lines:
        for v in (v1, v2):
            vertices.setdefault(v, len(vertices))
    out = ['namespace = "zdoom";\n']
    for t in grid.things:
        out.append(_block("thing", {"x": float(t.x), "y": float(t.y), "angle": int(t.angle),
                                    "type": int(t.type), **dict.fromkeys(FLAGS, True)}))
    for (x, y), _ in sorted(vertices.items(), key=lambda kv: kv[1]):
        out.append(_block("vertex", {"x": float(grid.origin[0] + x * grid.unit),
                                     "y": float(grid.origin[1] + y * grid.unit)}))
    sides: list[dict[str, object]] = []
    for v1, v2, front, back, tex in lines:
        if back < 0:
            sides.append({"sector": front, "texturemiddle": tex})
            out.append(_block("linedef", {"v1": vertices[v1], "v2": vertices[v2],
                                          "sidefront": len(sides) - 1, "blocking": True}))
        else:
            sides.append({"sector": front, "texturebottom": step, "texturetop": wall})
            sides.append({"sector": back, "texturebottom": step, "texturetop": wall})
            out.append(_block("linedef", {"v1": vertices[v1], "v2": vertices[v2],
                                          "sidefront": len(sides) - 2, "sideback": len(sides) - 1,
                                          "twosided": True}))
    out.extend(_block("sidedef", s) for s in sides)
    for s in grid.sectors:
        out.append(_block("sector", {"heightfloor": s.floor, "heightceiling": s.ceiling,
                                     "texturefloor": s.floor_flat, "textureceiling": s.ceiling_flat,
                                     "lightlevel": s.light}))
    return "\n".join(out)


def wad_bytes(maps: dict[str, str]) -> bytes:
    """A PWAD holding each map as its marker lump, ``TEXTMAP`` and ``ENDMAP`` (no nodes)."""
    lumps: list[tuple[str, bytes]] = []
    for name, text in maps.items():
        if not (1 <= len(name) <= 8 and name.isascii() and name.isalnum()):
            raise ValueError(f"map name {name!r}: 1-8 ASCII letters and digits")
        lumps += [(name.upper(), b""), ("TEXTMAP", text.encode("ascii")), ("ENDMAP", b"")]
    body, directory, offset = bytearray(), bytearray(), 12
    for name, data in lumps:
        directory += struct.pack("<ii8s", offset + len(body), len(data), name.encode("ascii"))
        body += data
    return b"PWAD" + struct.pack("<ii", len(lumps), 12 + len(body)) + bytes(body) + bytes(directory)


# ------------------------------------------------------------------------ the two layouts

#: map units per maze cell: DeepMind Lab's text levels draw 100 (``cellSize``), walls as high
#: as a cell; explab's first drawing (``v1``) used 128 and a 128-unit ceiling
MAZE_UNIT, MAZE_UNIT_V1 = 100.0, 128.0
DECAL_RATE = 0.1


@dataclass
class Layout:
    """One episode's map and where its objects are, in map units."""

    grid: GridMap
    spawns: np.ndarray  # [K, 2] where the player may (re)spawn
    goal: tuple[float, float] | None = None
    text: str = ""  # labmaze's entity layer, for a look


def maze_cells(text: str) -> tuple[np.ndarray, list[tuple[int, int]], list[tuple[int, int]]]:
    """labmaze's entity layer (rows from the top, ``*`` a wall) as ``cells[x, y]`` (0 floor,
    -1 solid, y up) with its ``P`` (spawn) and ``G`` (goal) cells."""
    rows = [r for r in text.split("\n") if r]
    h, w = len(rows), len(rows[0])
    cells = np.full((w, h), -1, dtype=np.int64)
    spawns, goals = [], []
    for r, row in enumerate(rows):
        for c, ch in enumerate(row):
            if ch != "*":
                cells[c, h - 1 - r] = 0
            if ch == "P":
                spawns.append((c, h - 1 - r))
            elif ch == "G":
                goals.append((c, h - 1 - r))
    return cells, spawns, goals


def wall_faces(cells: np.ndarray) -> list[tuple[tuple[int, int], tuple[int, int]]]:
    """Every unit cell face between a floor cell and a solid one (or the map's edge), as a
    sorted vertex pair in grid units: the faces a decal may cover."""
    return sorted({tuple(sorted((v1, v2))) for v1, v2, _, back in _edges(np.asarray(cells)) if back < 0})


def check_layout(layout: str, fruit: str = "all") -> None:
    if layout not in LAYOUTS:
        raise ValueError(f"lab3d layout {layout!r}: choose one of {', '.join(LAYOUTS)}")
    if fruit not in FRUITS:
        raise ValueError(f"lab3d fruit {fruit!r}: choose one of {', '.join(FRUITS)}")


def keep_fruit(things: list[Thing], fruit: str) -> list[Thing]:
    """``things`` less the fruit that a rung of the ladder (``fruit``) leaves out."""
    gone = {"all": (), "lemon_melon": (APPLE,), "melon": (APPLE, LEMON)}[fruit]
    return [t for t in things if t.type not in gone]


def maze_layout(size: int, rooms: int, room_min: int, room_max: int, seed: int,
                rng: np.random.Generator, goals_per_room: int = 4, layout: str = "dmlab") -> Layout:
    """DeepMind Lab's explore maze (``factories/explore/factory.lua``: 5 spawns and
    ``goals_per_room`` goal candidates a room, no extra connections), drawn by labmaze from
    ``seed``; the goal one of the ``G`` cells, the start one of the ``P`` cells, both drawn
    from ``rng``. The goal's cell has a lit floor of its own and a lamp.

    ``dmlab``: as DeepMind Lab's text levels build it: 100-unit cells and walls, the sky
    above (its skybox: a fixed directional cue), a second texture on each wall face with
    probability 0.1 (its decals), and every spawn facing angle 0 (``translate_text_level``'s
    ``AddSpawn(i, j, 0, 0)``). ``v1``: 128-unit cells, a dark ceiling, one wall texture and
    a random facing."""
    import labmaze

    check_layout(layout)
    maze = labmaze.RandomMaze(height=size, width=size, max_rooms=rooms, room_min_size=room_min,
                              room_max_size=room_max, spawns_per_room=5, objects_per_room=goals_per_room,
                              extra_connection_probability=0.0, random_seed=int(seed))
    text = str(maze.entity_layer)
    cells, spawns, goals = maze_cells(text)
    if not spawns or not goals:  # labmaze always places them in its rooms; be explicit
        raise RuntimeError(f"labmaze seed {seed} gave a maze without spawns or goals:\n{text}")
    gx, gy = goals[int(rng.integers(len(goals)))]
    cells[gx, gy] = 1
    if layout == "v1":
        grid = GridMap(cells, MAZE_UNIT_V1, [Sector(), Sector(floor_flat=GOAL_FLAT)])
        angle = int(rng.integers(360))
    else:
        sky = {"ceiling": int(MAZE_UNIT), "ceiling_flat": SKY_FLAT}
        faces = wall_faces(cells)
        picked = rng.random(len(faces)) < DECAL_RATE
        grid = GridMap(cells, MAZE_UNIT, [Sector(**sky), Sector(floor_flat=GOAL_FLAT, **sky)],
                       decals=frozenset(f for f, p in zip(faces, picked) if p))
        angle = 0
    sx, sy = spawns[int(rng.integers(len(spawns)))]
    goal = grid.centre(gx, gy)
    grid.things = [Thing(*grid.centre(sx, sy), PLAYER_START, angle), Thing(*goal, GOAL_MARKER)]
    return Layout(grid, np.asarray([grid.centre(x, y) for x, y in spawns]), goal, text)


# Stairway to Melon, from DeepMind Lab's stairway_to_melon.map (its floor at z = 8 is 0 here):
# a ring corridor 64 units wide between an outer box of +-512 and a solid block of +-448, as
# 16 x 16 cells of 64 units from (-512, -512). The spawn at (0, -480) faces north, 32 units
# from the block's wall. West of it the lemon (-128, -480); then the west side climbs 15 rises
# of 16 units, each step 64 deep (y -448 to 448), to a platform 240 up along the north side
# (x -512 to 0) with the melon at (-40, 480). East of the spawn 14 apples run along the centre
# line, east, north, then west, to the platform's 240-unit face under the melon.
STAIR_CELL = 64.0
STAIR_ORIGIN = (-512.0, -512.0)
STAIR_RISES, STAIR_RISE = 15, 16
STAIR_CEILING = 312  # the sky brush's underside, 320, less the floor's 8
STAIR_START = (0.0, -480.0)
LEMON_AT = (-128.0, -480.0)
MELON_AT = (-40.0, 480.0)
APPLES_AT = ([(x, -480.0) for x in (128, 256, 384, 480)] + [(480.0, y) for y in (-320, -192, -64, 64, 192, 320, 480)]
             + [(x, 480.0) for x in (384, 256, 128)])


def stairway_layout(layout: str = "dmlab", fruit: str = "all") -> Layout:
    """Stairway to Melon (see above; ``v1``: explab's first drawing, :data:`STAIRWAY`), with
    the fruit ``fruit`` names (:data:`FRUITS`). Sector 0 the ground, 1-14 the steps, 15 the
    platform, all under one sky 312 units up."""
    check_layout(layout, fruit)
    if layout == "v1":
        lay = _stairway_v1()
        lay.grid.things = keep_fruit(lay.grid.things, fruit)
        return lay
    n = 16
    cells = np.full((n, n), -1, dtype=np.int64)
    cells[:, 0] = 0  # the south side, spawn and lemon
    cells[n - 1, :] = 0  # the east side
    cells[n // 2:, n - 1] = 0  # the north side east of the platform: the apples' dead end
    cells[0, 1:n - 1] = np.arange(1, n - 1)  # the west side: a step a cell
    cells[:n // 2, n - 1] = STAIR_RISES  # the platform
    sectors = [Sector(floor=STAIR_RISE * k, ceiling=STAIR_CEILING, ceiling_flat=SKY_FLAT)
               for k in range(STAIR_RISES + 1)]
    things = [Thing(*STAIR_START, PLAYER_START, 90), Thing(*LEMON_AT, LEMON), Thing(*MELON_AT, MELON),
              *(Thing(x, y, APPLE) for x, y in APPLES_AT)]
    grid = GridMap(cells, STAIR_CELL, sectors, keep_fruit(things, fruit), origin=STAIR_ORIGIN)
    return Layout(grid, np.asarray([STAIR_START]), None, "")


STAIR_UNIT = 32.0  # map units per cell of the v1 stairway's drawing
STEPS, STEP_RISE = 16, 16  # v1: 16 steps of 16 units, the melon's level 256 units up
#: explab's first Stairway to Melon (``layout=v1``), top row north, 32 units a character.
#: ``#`` solid, ``.`` the ground, ``s`` the start (facing north, between the two paths'
#: mouths), ``a`` apples, ``l`` the lemon, ``0``-``9`` and ``A``-``F`` the 16 steps, ``m`` the
#: melon on its platform ``p``.
STAIRWAY = """
######################
#############pppp#####
#############pmpp#####
#############pppp#####
#############pppp#####
#############FFFF#####
#############EEEE#####
#############DDDD#####
#############CCCC#####
#############BBBB#####
#...........#AAAA#####
#..a.....a..#9999#####
#.....a.....#8888#####
#...........#7777#####
#.a..###..a.#6666#####
#....###....#5555#####
#....###....#4444#####
#..a.###.a..#3333#####
#....###....#2222#####
#.a..###....#1111#####
#....###..a.#0000#####
#..a.###....#...######
#....###....#.l.######
#.a..###.a..#...######
#....###....#...######
#..a.###.........#####
#....###.........#####
#....###....s....#####
#.a..###.........#####
######################
"""


def _stairway_v1() -> Layout:
    """The v1 stairway as a :class:`GridMap`: sector 0 the ground, 1-16 the steps, 17 the
    platform; every sector's ceiling 128 units above its floor."""
    rows = [r for r in STAIRWAY.split("\n") if r]
    h, w = len(rows), len(rows[0])
    steps = "0123456789ABCDEF"
    cells = np.full((w, h), -1, dtype=np.int64)
    things: list[Thing] = []
    start = None
    for r, row in enumerate(rows):
        y = h - 1 - r
        for x, ch in enumerate(row):
            if ch == "#":
                continue
            cells[x, y] = steps.index(ch) + 1 if ch in steps else STEPS + 1 if ch in "pm" else 0
            centre = ((x + 0.5) * STAIR_UNIT, (y + 0.5) * STAIR_UNIT)
            kind = {"a": APPLE, "l": LEMON, "m": MELON}.get(ch)
            if kind is not None:
                things.append(Thing(*centre, kind))
            elif ch == "s":
                start = centre
    sectors = [Sector(floor=k * STEP_RISE, ceiling=k * STEP_RISE + 128) for k in range(STEPS + 1)]
    sectors.append(Sector(floor=STEPS * STEP_RISE, ceiling=STEPS * STEP_RISE + 128))
    grid = GridMap(cells, STAIR_UNIT, sectors, [Thing(*start, PLAYER_START, 90), *things])
    return Layout(grid, np.asarray([start]), None, STAIRWAY.strip("\n"))


def connected(cells: np.ndarray, seed: tuple[int, int]) -> np.ndarray:
    """The cells (not solid) reachable from ``seed`` through shared edges."""
    free = np.asarray(cells) >= 0
    reach = np.zeros_like(free)
    reach[seed] = True
    while True:
        grown = reach.copy()
        grown[1:] |= reach[:-1]
        grown[:-1] |= reach[1:]
        grown[:, 1:] |= reach[:, :-1]
        grown[:, :-1] |= reach[:, 1:]
        grown &= free
        if np.array_equal(grown, reach):
            return reach
        reach = grown
