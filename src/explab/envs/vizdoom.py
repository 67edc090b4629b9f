"""``vizdoom:``: ViZDoom's MyWayHome maze in three difficulties, as in Pathak et al. (2017).

The maze and its goal (a GreenArmor whose pickup runs ``Exit_Normal``) come from the WAD that
the ``vizdoom`` package bundles; no WAD ships with explab. Its ENTER script puts the player
on a random MapSpot (TIDs 10-26) facing a random way: that is ``MyWayHome-Dense``. The sparse
variants start every episode on one far spot with one facing; they are made by patching two
map variables and the angle of that script in the compiled ACS (``BEHAVIOR``), checked byte
for byte against the bundled original first, and cached (see :func:`variant_wad`).

Observations are ``obs_size`` x ``obs_size`` grayscale frames (HWC, ``frame_stack``
channels), area-filtered down from a small native render; actions are no-op, forward, turn
left, turn right, each repeated ``frame_skip`` tics. The reward is 1 at the armour and 0
otherwise. A game lives in the process that first resets it (never forked) and cannot be
saved, so a resumed run starts fresh episodes.

``vizdoom`` is imported only when a game or its files are needed, so explab imports without
it; choosing a ``vizdoom:`` id then raises one ConfigError naming the extra to install.
"""

from __future__ import annotations

import hashlib
import math
import os
import re
import struct
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache, partial
from pathlib import Path
from typing import Any, ClassVar, Literal

import gymnasium as gym
import numpy as np

from explab.core.stopping import shielded
from explab.envs.probe import PositionProbe, Probe
from explab.envs.suite import Suite, split_env_id, vectorize
from explab.errors import ConfigError
from explab.registry import SUITES

WAD_NAME = "my_way_home.wad"
GOAL = (1040.0, -352.0)  # the GreenArmor (TID 22)
# The script's MapSpot TIDs 10..26. TID 22 is the armour's too, yet GetActorX(22) finds the
# MapSpot at (694, 58): no dense start lands on the goal (150 seeded resets hit all 17 spots).
FIRST_SPOT, NUM_SPOTS = 10, 17
# ACS angles are fixed point turns: 0.0 east, 0.25 north, 0.5 west.
EAST, WEST = 0x0000, 0x8000


@dataclass(frozen=True)
class Variant:
    """Where episodes start: one MapSpot TID and a fixed ACS angle, or the map's own draw."""

    spot: int | None = None
    angle: int | None = None


VARIANTS: dict[str, Variant] = {
    "MyWayHome-Dense": Variant(),
    "MyWayHome-Sparse": Variant(spot=10, angle=EAST),  # (240, -176), a long way from the goal
    "MyWayHome-VerySparse": Variant(spot=15, angle=WEST),  # (544, -672), the farthest room
}

#: Discrete action -> (MOVE_FORWARD, TURN_LEFT, TURN_RIGHT)
ACTIONS: tuple[list[float], ...] = ([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0])
RESOLUTIONS = ("160x120", "320x240", "640x480")
INSTALL = "pip install 'explab[vizdoom]'"


def require_vizdoom() -> Any:
    try:
        import vizdoom
    except ImportError:
        raise ConfigError(
            f"config key 'env.id': the vizdoom: suite needs the vizdoom package, which is not "
            f"installed. Install it with `{INSTALL}`"
        ) from None
    return vizdoom


# ---------------------------------------------------------------------------------- the WAD


class WadError(ConfigError):
    """The bundled WAD is not the one the variants were made from."""


def source_wad() -> Path:
    return Path(require_vizdoom().scenarios_path) / WAD_NAME


def read_lumps(data: bytes) -> dict[str, tuple[int, int]]:
    """Lump name -> (offset, size) of a WAD's directory."""
    if len(data) < 12 or data[:4] not in (b"PWAD", b"IWAD"):
        raise WadError("not a WAD file (no PWAD/IWAD header)")
    count, table = struct.unpack_from("<ii", data, 4)
    lumps = {}
    for i in range(count):
        offset, size, name = struct.unpack_from("<ii8s", data, table + 16 * i)
        lumps[name.rstrip(b"\0").decode("ascii")] = (offset, size)
    return lumps


def _pcode(code: bytes, pc: int) -> tuple[int, int]:
    """(p-code, next pc) in ACSe's compact form: codes from 240 take a second byte."""
    op = code[pc]
    if op >= 240:
        return 240 + ((op - 240) << 8) + code[pc + 1], pc + 2
    return op, pc + 1


# The compact ACS of MyWayHome's ENTER script (script 2), as (p-code, operand bytes):
# target_id = random(map_point_start_id, map_point_start_id + map_points - 1)
# SetActorPosition(0, GetActorX(target_id), GetActorY(target_id), 0.0, 0)
# SetActorAngle(0, random(0.0, 1.0)); reward = 0; ClearInventory();
PUSHNUMBER, ADD, SUBTRACT, ASSIGNSCRIPTVAR, PUSHSCRIPTVAR, PUSHMAPVAR = 3, 14, 15, 25, 28, 29
DROP, RANDOM, CLEARINVENTORY, PUSHBYTE, PUSH2BYTES, ASSIGNGLOBALVAR = 54, 57, 142, 167, 176, 181
GETACTORX, GETACTORY, DUP, SETACTORANGLE, SETACTORPOSITION, TERMINATE = 196, 197, 216, 276, 283, 1
ENTER_SCRIPT: tuple[tuple[int, bytes], ...] = (
    (PUSHMAPVAR, b"\x02"), (PUSHMAPVAR, b"\x02"), (PUSHMAPVAR, b"\x03"), (ADD, b""),
    (PUSHBYTE, b"\x01"), (SUBTRACT, b""), (RANDOM, b""), (ASSIGNSCRIPTVAR, b"\x00"),
    (PUSHBYTE, b"\x00"), (PUSHSCRIPTVAR, b"\x00"), (GETACTORX, b""),
    (PUSHSCRIPTVAR, b"\x00"), (GETACTORY, b""), (PUSH2BYTES, b"\x00\x00"),
    (SETACTORPOSITION, b""), (DROP, b""),
    (PUSH2BYTES, b"\x00\x00"), (PUSHNUMBER, struct.pack("<i", 0x10000)),  # 0 (the player), 0.0; 1.0
    (RANDOM, b""), (SETACTORANGLE, b""),
    (PUSHBYTE, b"\x00"), (ASSIGNGLOBALVAR, b"\x00"), (CLEARINVENTORY, b""), (TERMINATE, b""),
)
OPERAND_BYTES = {PUSHNUMBER: 4, PUSHBYTE: 1, PUSH2BYTES: 2, PUSHMAPVAR: 1, PUSHSCRIPTVAR: 1,
                 ASSIGNSCRIPTVAR: 1, ASSIGNGLOBALVAR: 1}
KNOWN_PCODES = frozenset(op for op, _ in ENTER_SCRIPT) | {DUP}  # DUP: in the patched script
ANGLE_AT = 16  # ENTER_SCRIPT index of the PUSH2BYTES that opens SetActorAngle's arguments
MAP_VARS = (0x05200000, 22, FIRST_SPOT, NUM_SPOTS)  # armour_x = 1312.0, armour_tid, spots


def disassemble(code: bytes, pc: int, count: int) -> list[tuple[int, int, bytes]]:
    """``count`` instructions from ``pc`` as (address, p-code, operand bytes), for the
    p-codes of :data:`ENTER_SCRIPT` (anything else has unknown operands and stops here)."""
    out = []
    for _ in range(count):
        start = pc
        op, pc = _pcode(code, pc)
        if op not in KNOWN_PCODES:
            raise WadError(f"unexpected ACS p-code {op} at {start}")
        n = OPERAND_BYTES.get(op, 0)
        out.append((start, op, code[pc:pc + n]))
        pc += n
    return out


def _chunks(behavior: bytes) -> dict[bytes, tuple[int, int]]:
    """Chunk id -> (payload offset, size) of a compact enhanced (ACSe) BEHAVIOR lump. Its
    header's directory offset points at an old-format stub directory, preceded by the
    format's marker and, before that, the real chunks' offset."""
    if behavior[:4] != b"ACS\0":
        raise WadError("BEHAVIOR is not compiled ACS")
    (directory,) = struct.unpack_from("<I", behavior, 4)
    if behavior[directory - 4:directory] != b"ACSe":
        raise WadError("BEHAVIOR is not in ZDoom's compact enhanced ACS format (ACSe)")
    (pos,) = struct.unpack_from("<I", behavior, directory - 8)
    end = directory - 8
    chunks = {}
    while pos + 8 <= end:
        name, size = behavior[pos:pos + 4], struct.unpack_from("<I", behavior, pos + 4)[0]
        chunks[name] = (pos + 8, size)
        pos += 8 + size
    return chunks


@dataclass(frozen=True)
class Patch:
    """Where, in the BEHAVIOR lump, a variant's bytes go."""

    spots_at: int  # map_point_start_id and map_points, 8 bytes in MINI
    angle_at: int  # the 8 bytes pushing SetActorAngle's tid and random()'s two bounds


def locate(behavior: bytes) -> Patch:
    """Find the map variables and the ENTER script's angle, checking every byte around them
    against the bundled MyWayHome, so that another WAD is refused rather than mis-patched."""
    chunks = _chunks(behavior)
    if b"MINI" not in chunks or b"SPTR" not in chunks:
        raise WadError("BEHAVIOR has no MINI (map variable values) or SPTR (scripts) chunk")
    at, size = chunks[b"MINI"]
    values = struct.unpack_from(f"<{size // 4}i", behavior, at)
    if values[0] != 0 or tuple(values[1:5]) != MAP_VARS:
        raise WadError(f"the map variables are {values}, not MyWayHome's (0, {MAP_VARS})")
    at_sptr, size = chunks[b"SPTR"]
    scripts = {}
    for i in range(size // 8):
        number, kind, _argc, address = struct.unpack_from("<hBBI", behavior, at_sptr + 8 * i)
        scripts[number] = (kind, address)
    if scripts.get(2, (None,))[0] != 4:
        raise WadError("script 2 is not an ENTER script")
    try:
        code = disassemble(behavior, scripts[2][1], len(ENTER_SCRIPT))
    except (WadError, IndexError) as err:
        raise WadError(f"the ENTER script is not MyWayHome's random MapSpot and angle ({err})") from None
    if tuple((op, arg) for _, op, arg in code) != ENTER_SCRIPT:
        raise WadError("the ENTER script is not MyWayHome's random MapSpot and angle")
    return Patch(spots_at=at + 12, angle_at=code[ANGLE_AT][0])


def patch_behavior(behavior: bytes, variant: Variant) -> bytes:
    """MINI's map_point_start_id/map_points set to ``spot``/1, and ``random(0.0, 1.0)`` to
    ``random(angle, angle)``. The original pushes its 0 (the player's tid) and 0.0 as two
    bytes and 1.0 as a number (8 bytes); a half turn fits in no byte, so the same 8 bytes
    become: push byte 0, push number ``angle``, DUP. Lengths, addresses and the one random()
    draw (which keeps the game's RNG stream as it was) stay as they were."""
    if variant.spot is None:
        return behavior
    where = locate(behavior)
    out = bytearray(behavior)
    struct.pack_into("<ii", out, where.spots_at, variant.spot, 1)
    out[where.angle_at:where.angle_at + 8] = (
        bytes([PUSHBYTE, 0, PUSHNUMBER]) + struct.pack("<i", variant.angle) + bytes([DUP])
    )
    return bytes(out)


def patch_wad(data: bytes, variant: Variant) -> bytes:
    offset, size = read_lumps(data)["BEHAVIOR"]
    patched = patch_behavior(data[offset:offset + size], variant)
    return data[:offset] + patched + data[offset + size:]


def cache_dir() -> Path:
    """``$XDG_CACHE_HOME/explab/vizdoom`` (``~/.cache/...``), or the temporary directory's
    where that cannot be made (a read-only home)."""
    root = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    path = Path(root) / "explab" / "vizdoom"
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError:
        import tempfile

        path = Path(tempfile.gettempdir()) / "explab-vizdoom"
        path.mkdir(parents=True, exist_ok=True)
    return path


def variant_wad(name: str) -> Path:
    """The WAD of one variant: the bundled file for Dense, else a patched copy cached under
    a name holding the source's hash. It is written atomically (a temporary file, then a
    rename), so workers that make it at once cannot read half a file."""
    from explab.core.atomic import atomic_write

    src = source_wad()
    data = src.read_bytes()
    try:  # refuse an unexpected WAD, for every variant: the probe reads its map too
        offset, size = read_lumps(data)["BEHAVIOR"]
        locate(data[offset:offset + size])
    except (WadError, KeyError, struct.error) as err:
        raise WadError(
            f"'{src}' is not the MyWayHome WAD that the vizdoom: variants are made from "
            f"({err}). Reinstall vizdoom as explab pins it: `{INSTALL}`"
        ) from None
    variant = VARIANTS[name]
    if variant.spot is None:
        return src
    digest = hashlib.sha256(data).hexdigest()[:16]
    path = cache_dir() / f"my_way_home-{name}-{digest}.wad"
    if not path.is_file():
        patched = patch_wad(data, variant)

        def write(tmp: str) -> None:
            Path(tmp).write_bytes(patched)

        atomic_write(path, write)
    return path


# ---------------------------------------------------------------------------- map geometry

_BLOCK = re.compile(r"(\w+)\s*\{([^{}]*)\}")
_FIELD = re.compile(r"(\w+)\s*=\s*(\"(?:[^\"\\]|\\.)*\"|[^;]+?)\s*;")


def _udmf_value(raw: str) -> Any:
    if raw.startswith('"'):
        return raw[1:-1]
    if raw.lower() in ("true", "false"):
        return raw.lower() == "true"
    for number in (lambda r: int(r, 0), float):
        try:
            return number(raw)
        except ValueError:
            pass
    return raw  # a keyword


def parse_udmf(text: str) -> dict[str, list[dict[str, Any]]]:
    """Block kind -> its blocks' fields (numbers, bools, strings) of a UDMF TEXTMAP."""
    text = re.sub(r"/\*.*?\*/", " ", text, flags=re.DOTALL)
    text = re.sub(r"//[^\n]*", " ", text)
    out: dict[str, list[dict[str, Any]]] = {}
    for kind, body in _BLOCK.findall(text):
        fields: dict[str, Any] = {}
        for key, raw in _FIELD.findall(body):
            key = key.lower()
            fields[key] = _udmf_value(raw)
        out.setdefault(kind.lower(), []).append(fields)
    return out


@dataclass
class MapGeometry:
    """The maze as drawn by its UDMF: walls (one-sided lines) and the things' positions."""

    walls: np.ndarray  # [K, 4] x1, y1, x2, y2
    low: np.ndarray  # (xmin, ymin) of the vertices
    high: np.ndarray  # (xmax, ymax)
    spots: dict[int, tuple[float, float]]  # MapSpot TID -> (x, y)


@lru_cache(maxsize=4)
def map_geometry(path: str | None = None) -> MapGeometry:
    data = Path(path or source_wad()).read_bytes()
    offset, size = read_lumps(data)["TEXTMAP"]
    udmf = parse_udmf(data[offset:offset + size].decode("latin-1"))
    xy = np.asarray([(v["x"], v["y"]) for v in udmf["vertex"]], dtype=np.float64)
    walls = np.asarray([(*xy[ld["v1"]], *xy[ld["v2"]]) for ld in udmf["linedef"]
                        if "sideback" not in ld], dtype=np.float64)
    spots = {int(t["id"]): (float(t["x"]), float(t["y"])) for t in udmf.get("thing", [])
             if t.get("type") == 9001 and "id" in t}  # 9001: MapSpot
    return MapGeometry(walls, xy.min(axis=0), xy.max(axis=0), spots)


def spawn_spots(name: str, geometry: MapGeometry) -> np.ndarray:
    """[K, 2] positions an episode of variant ``name`` can start at."""
    variant = VARIANTS[name]
    tids = range(FIRST_SPOT, FIRST_SPOT + NUM_SPOTS) if variant.spot is None else [variant.spot]
    return np.asarray([geometry.spots[t] for t in tids], dtype=np.float64)


PLAYER_RADIUS = 16.0


def raster_map(geometry: MapGeometry, cell: float, sub: int, seeds: np.ndarray) -> dict[str, Any]:
    """The walls drawn on a grid ``sub`` times finer than the probe's cells, and the fine
    pixels a player's centre can reach from ``seeds`` (the walls grown by its radius, then a
    4-connected flood fill). A probe cell is reachable when any of its pixels is."""
    fine = cell / sub
    nx = int(np.ceil((geometry.high[0] - geometry.low[0]) / cell))
    ny = int(np.ceil((geometry.high[1] - geometry.low[1]) / cell))
    shape = (nx * sub, ny * sub)
    wall = np.zeros(shape, dtype=bool)
    for x1, y1, x2, y2 in geometry.walls:
        n = int(np.ceil(np.hypot(x2 - x1, y2 - y1) / (fine / 2))) + 1
        t = np.linspace(0.0, 1.0, n)
        px = ((x1 + t * (x2 - x1)) - geometry.low[0]) / fine
        py = ((y1 + t * (y2 - y1)) - geometry.low[1]) / fine
        wall[np.clip(px.astype(int), 0, shape[0] - 1), np.clip(py.astype(int), 0, shape[1] - 1)] = True
    blocked = wall.copy()
    grow = int(np.floor(PLAYER_RADIUS / fine))  # stays a little inside the radius: doorways stay open
    for _ in range(max(grow - 1, 0)):
        blocked = _dilate(blocked)
    free = ~blocked
    reach = np.zeros(shape, dtype=bool)
    idx = np.floor((seeds - geometry.low) / fine).astype(int)
    reach[idx[:, 0], idx[:, 1]] = True
    reach &= free
    while True:
        grown = _dilate(reach, diagonal=False) & free
        if np.array_equal(grown, reach):
            break
        reach = grown
    return {"wall": wall, "reach": reach, "fine": fine, "cells": (nx, ny)}


def _dilate(mask: np.ndarray, diagonal: bool = True) -> np.ndarray:
    out = mask.copy()
    out[1:] |= mask[:-1]
    out[:-1] |= mask[1:]
    out[:, 1:] |= mask[:, :-1]
    out[:, :-1] |= mask[:, 1:]
    if diagonal:
        out[1:, 1:] |= mask[:-1, :-1]
        out[:-1, :-1] |= mask[1:, 1:]
        out[1:, :-1] |= mask[:-1, 1:]
        out[:-1, 1:] |= mask[1:, :-1]
    return out


def plan_image(wall: np.ndarray, reach: np.ndarray) -> np.ndarray:
    """An RGB picture of the maze (rows from the top, as images are): dark walls, light
    floor where a player can go, white elsewhere."""
    img = np.full((*wall.shape, 3), 255, dtype=np.uint8)
    img[reach] = (228, 228, 228)
    img[wall] = (40, 40, 40)
    return np.ascontiguousarray(img.transpose(1, 0, 2)[::-1])


def make_probe(name: str, cell: float) -> PositionProbe:
    geometry = map_geometry()
    spawns = spawn_spots(name, geometry)
    sub = max(1, round(cell / 4.0))  # pixels of about 4 map units
    r = raster_map(geometry, float(cell), sub, spawns)
    nx, ny = r["cells"]
    reachable = r["reach"].reshape(nx, sub, ny, sub).any(axis=(1, 3))
    return PositionProbe(
        low=tuple(geometry.low), cell=float(cell), shape=(nx, ny), reachable=reachable,
        extra={"plan": plan_image(r["wall"], r["reach"]), "spawns": spawns,
               "goals": np.asarray([GOAL])},
    )


# -------------------------------------------------------------------------------- the env


def box_weights(n_in: int, n_out: int) -> np.ndarray:
    """``[n_out, n_in]``: row i averages input pixels over ``[i, i + 1) * n_in / n_out``,
    each weighted by how much of it that interval covers (an area filter)."""
    width = n_in / n_out
    edges = np.arange(n_out + 1) * width
    px = np.arange(n_in)[None, :]
    overlap = np.minimum(edges[1:, None], px + 1) - np.maximum(edges[:-1, None], px)
    return (np.clip(overlap, 0.0, None) / width).astype(np.float32)


#: the cores this process could use when explab imported this module, before any pin
_CORES = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []


def pin_to_core(index: int) -> None:
    """Pin the calling thread (and the processes it starts from now on) to the ``index``-th
    core, round robin, of those the process could use at import."""
    if _CORES:
        os.sched_setaffinity(0, {_CORES[index % len(_CORES)]})


def unpin() -> None:
    """Give the calling thread back every core it could use at import. A thread started
    while it is pinned keeps that one core (torch's second thread then shares it with the
    first), so whatever builds a Trainer after a pinned env in the same process calls this
    first (docs/performance.md measures the cost)."""
    if _CORES:
        os.sched_setaffinity(0, set(_CORES))


class BoxFilter:
    """``[h, w]`` frames area-filtered to ``[n, n]`` as two matrix products. The weights
    repeat every ``h / gcd(h, n)`` rows (``w / gcd(w, n)`` columns), so each product runs
    over one period with the periods side by side: the same result as the dense
    ``[n, h] @ frame @ [w, n]`` in a quarter of the multiply-adds (and, between two engine
    tics, half the time)."""

    def __init__(self, h: int, w: int, n: int) -> None:
        self.h, self.w, self.n = h, w, n
        self.gr, self.gc = math.gcd(h, n), math.gcd(w, n)
        self.rows = box_weights(h // self.gr, n // self.gr)  # one period: [n / gr, h / gr]
        self.cols = np.ascontiguousarray(box_weights(w // self.gc, n // self.gc).T)

    def __call__(self, frame: np.ndarray) -> np.ndarray:
        h, w, n, gr, gc = self.h, self.w, self.n, self.gr, self.gc
        x = frame.reshape(gr, h // gr, w).transpose(1, 0, 2).reshape(h // gr, gr * w)
        y = self.rows @ x.astype(np.float32)  # [n / gr, gr * w]: every period's rows at once
        y = y.reshape(n // gr, gr, w).transpose(1, 0, 2).reshape(n * gc, w // gc)
        return ((y @ self.cols).reshape(n, n) + 0.5).astype(np.uint8)


# ------------------------------------------------------------- engines outlive no controller
# A game's engine is a process of its own that does not watch the process driving it: killed
# outright (kill -9, the OOM killer, a pool's terminate), that process would leave its engines
# running with parent 1. So each process that makes games starts a small reaper, shielded from
# group signals, that it tells of each engine; when the pipe to it closes or its parent
# changes, the reaper kills the engines still listed, and exits.
_REAPER = r"""
import os, select, signal
parent, engines, buf = os.getppid(), set(), ""
while os.getppid() == parent:
    if select.select([0], [], [], 1.0)[0]:
        data = os.read(0, 4096).decode()
        if not data:
            break
        buf += data
        *words, buf = buf.split(" ")
        for w in filter(None, words):
            (engines.add if w[0] == "+" else engines.discard)(int(w[1:]))
for pid in engines:
    try:
        with open(f"/proc/{pid}/comm") as fh:
            if fh.read().strip() == "vizdoom":
                os.kill(pid, signal.SIGKILL)
    except OSError:
        pass
"""

_reaper: dict[str, Any] = {"pid": None, "proc": None, "known": set()}


def _new_engine() -> int | None:
    """The engine a game.init() just started: a child of this process named vizdoom that was
    not there before (None where there is no /proc)."""
    me, found = os.getpid(), None
    try:
        entries = [e for e in os.listdir("/proc") if e.isdigit()]
    except OSError:
        return None
    for entry in entries:
        try:
            with open(f"/proc/{entry}/stat") as fh:
                text = fh.read()
        except OSError:
            continue
        name, rest = text[text.index("(") + 1:text.rindex(")")], text[text.rindex(")") + 2:].split()
        if name == "vizdoom" and int(rest[1]) == me and int(entry) not in _reaper["known"]:
            found = int(entry)
    if found is not None:
        _reaper["known"].add(found)
    return found


def _tell_reaper(message: str) -> None:
    """Tell this process's reaper (started on first use) that an engine came or went."""
    import subprocess
    import sys

    if not message:
        return
    if _reaper["pid"] != os.getpid():  # none yet here (a forked child has its parent's)
        with shielded():
            _reaper["proc"] = subprocess.Popen([sys.executable, "-c", _REAPER], stdin=subprocess.PIPE,
                                               close_fds=True)
        _reaper["pid"] = os.getpid()
    try:
        _reaper["proc"].stdin.write(f"{message} ".encode())
        _reaper["proc"].stdin.flush()
    except (BrokenPipeError, OSError):
        pass


class VizDoomEnv(gym.Env):
    """One MyWayHome game. It is created on the first reset in the process that steps it
    (a game cannot be forked or pickled) and re-created if the env finds itself in another
    process. ``info["position"]`` is the player's (x, y) after every reset and step, the
    last one included (read from the game after it has ended, since no state is left)."""

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 35}

    def __init__(self, variant: str = "MyWayHome-Dense", frame_skip: int = 4, obs_size: int = 42,
                 frame_stack: int = 1, max_episode_steps: int = 525, resolution: str = "160x120",
                 render_mode: str | None = None, cheats: bool = False, core: int | None = None) -> None:
        if variant not in VARIANTS:
            raise ConfigError(f"unknown MyWayHome variant '{variant}'; choose {', '.join(VARIANTS)}")
        if render_mode not in (None, "rgb_array"):
            raise ConfigError(f"render_mode '{render_mode}': ViZDoom envs render rgb_array only")
        self.variant = variant
        self.frame_skip = frame_skip
        self.obs_size = obs_size
        self.frame_stack = frame_stack
        self.max_episode_steps = max_episode_steps
        self.resolution = resolution
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": max(1, round(35 / frame_skip))}  # real time
        self.cheats = cheats  # sv_cheats, for tests that warp the player
        self.core = core  # pin_to_core(core) before the game starts (vizdoom.pin_cores)
        self.observation_space = gym.spaces.Box(0, 255, (obs_size, obs_size, frame_stack), np.uint8)
        self.action_space = gym.spaces.Discrete(len(ACTIONS))
        self.game: Any = None
        self._pid: int | None = None
        self._frames = np.zeros((obs_size, obs_size, frame_stack), dtype=np.uint8)
        self._rgb: np.ndarray | None = None
        self._position = np.zeros(2)
        self._steps = 0
        self._return = 0.0
        self._vars: Any = None
        self._resize: BoxFilter | None = None  # made once the render's size is known
        self._engine: int | None = None  # the game's engine process

    # -------------------------------------------------------------------------- game
    def _make_game(self) -> Any:
        vzd = require_vizdoom()
        if self.core is not None:
            pin_to_core(self.core)
        game = vzd.DoomGame()
        game.load_config(os.path.join(vzd.scenarios_path, "my_way_home.cfg"))
        game.set_doom_scenario_path(str(variant_wad(self.variant)))
        game.set_doom_map("map01")
        game.set_screen_resolution(getattr(vzd.ScreenResolution, f"RES_{self.resolution.upper()}"))
        # Colour only when frames are recorded: GRAY8 is what the engine computes from RGB
        # (floor(0.21 R + 0.72 G + 0.07 B)), so both give the agent the same pixels.
        game.set_screen_format(vzd.ScreenFormat.RGB24 if self.render_mode else vzd.ScreenFormat.GRAY8)
        game.set_render_hud(False)
        game.set_living_reward(0.0)  # the cfg's -0.0001: the reward is the armour alone
        game.set_episode_timeout(0)  # the time limit is counted here, in agent steps
        game.set_available_buttons([vzd.Button.MOVE_FORWARD, vzd.Button.TURN_LEFT, vzd.Button.TURN_RIGHT])
        game.set_available_game_variables([vzd.GameVariable.POSITION_X, vzd.GameVariable.POSITION_Y])
        game.set_window_visible(False)
        game.set_sound_enabled(False)
        game.set_mode(vzd.Mode.PLAYER)
        # The engine rewrites its settings file as it exits (after close() returns): one
        # shared file in the cache, not one in the working directory. Every setting that
        # matters comes from here, so a file that another game is rewriting does no harm.
        game.set_doom_config_path(str(cache_dir() / "_vizdoom.ini"))
        if self.cheats:
            game.add_game_args("+sv_cheats 1")
        # The engine (a process of its own) inherits a blocked mask for Ctrl-C, SIGTERM and
        # SIGHUP: a signal to the process group would kill it mid-update (it has no use for
        # them), and this process, which gets it too, closes it once its run has saved.
        with shielded():
            game.init()
        self._engine = _new_engine()
        _tell_reaper(f"+{self._engine}" if self._engine else "")
        self._vars = (vzd.GameVariable.POSITION_X, vzd.GameVariable.POSITION_Y)
        return game

    def _ensure_game(self) -> Any:
        if self.game is None or self._pid != os.getpid():
            self.game = None  # a forked copy of another process's game is never touched
            self.game = self._make_game()
            self._pid = os.getpid()
        return self.game

    def _frame(self, buffer: np.ndarray) -> np.ndarray:
        if buffer.ndim == 3:  # RGB24, converted as the engine's GRAY8 is, bit for bit
            self._rgb = buffer
            r, g, b = (buffer[..., i].astype(np.float64) for i in range(3))
            buffer = np.floor(0.21 * r + 0.72 * g + 0.07 * b).astype(np.uint8)  # in this order
        if self._resize is None:
            self._resize = BoxFilter(*buffer.shape, self.obs_size)
        return self._resize(buffer)

    def _observe(self) -> None:
        state = self.game.get_state()
        frame = self._frame(state.screen_buffer)
        if self.frame_stack > 1:
            self._frames[..., :-1] = self._frames[..., 1:]
        self._frames[..., -1] = frame
        self._position = np.asarray(state.game_variables[:2], dtype=np.float64)

    # --------------------------------------------------------------------------- API
    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        return self._start_episode(self._ensure_game())

    def _start_episode(self, game: Any) -> tuple[np.ndarray, dict]:
        """A new episode of ``game``, seeded from the env's generator (so one reset seed fixes
        the whole run of episodes), its first frame filling the stack."""
        game.set_seed(int(self.np_random.integers(2**31 - 1)))
        game.new_episode()
        self._steps = 0
        self._return = 0.0
        self._observe()
        self._frames[...] = self._frames[..., -1:]
        return self._frames.copy(), {"position": self._position.copy()}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        if self.game is None:
            raise RuntimeError("reset() the env before stepping it")
        reward = float(self.game.make_action(ACTIONS[int(action)], self.frame_skip))
        self._steps += 1
        self._return += reward
        terminated = bool(self.game.is_episode_finished())  # the armour's Exit_Normal
        if terminated:
            # No state after the end: the position is read from the game itself and the
            # observation is the last frame seen (a terminal one, never bootstrapped from).
            self._position = np.asarray([self.game.get_game_variable(v) for v in self._vars])
        else:
            self._observe()
        truncated = not terminated and self._steps >= self.max_episode_steps
        info: dict[str, Any] = {"position": self._position.copy()}
        if terminated or truncated:
            info["is_success"] = bool(terminated and self._return > 0)
        return self._frames.copy(), reward, terminated, truncated, info

    def render(self) -> np.ndarray | None:
        return None if self._rgb is None else self._rgb.copy()

    def close(self) -> None:
        if self.game is not None and self._pid == os.getpid():
            self.game.close()
            if self._engine:
                _tell_reaper(f"-{self._engine}")
        self.game = None


# ------------------------------------------------------------------------------ the suite

def process_index(num_envs: int, mode: str, num_workers: int | None) -> list[int]:
    """Which process steps each env: 0 for this one, then the split workers' blocks (as
    :class:`~explab.envs.workers.SplitVectorEnv` cuts them) or one per async env."""
    if mode == "async":
        return list(range(1, num_envs + 1))
    if mode in ("split", "worker"):
        from explab.envs.workers import _blocks, default_num_workers

        workers = default_num_workers() if num_workers is None else num_workers
        if mode == "worker":  # no block here: worker k steps block k - 1
            workers = max(1, min(int(workers), num_envs))
            return [k + 1 for k, (a, b) in enumerate(_blocks(num_envs, workers)) for _ in range(a, b)]
        workers = max(0, min(int(workers), num_envs - 1))
        return [k for k, (a, b) in enumerate(_blocks(num_envs, workers + 1)) for _ in range(a, b)]
    return [0] * num_envs


@dataclass
class VizDoomConfig:
    """The ``vizdoom.`` section."""

    # Tics each action is repeated for (Pathak et al.'s 4); the agent sees the last one.
    frame_skip: int = 4
    # Observations are obs_size x obs_size grayscale, box-filtered from the native render.
    obs_size: int = 42
    # The last k frames as channels (1: the LSTM core, or none, carries the history).
    frame_stack: int = 1
    # The native render the frames are downscaled from (small is fast).
    resolution: Literal["160x120", "320x240", "640x480"] = "160x120"
    # Game time per episode: 2100 tics, i.e. 525 agent steps at frame_skip 4.
    # env.max_episode_steps, when set, gives the limit in agent steps instead.
    episode_tics: int = 2100
    # Map units per cell of the exploration maps (a player is 32 units wide).
    probe_cell: int = 32
    # Pin each process that steps games to one core, with its games' engine processes (made
    # after the pin, they inherit it): this process, then each split worker or async env, on
    # the cores it may use in turn. A game's engine is a process of its own that the stepping
    # process waits on at every action; on a VM, waking it on another core costs more than
    # the tics themselves (about 3x fewer steps/s on this project's 2-core VM). Opt-in: it
    # pins this process for good (torch threads made later included), and independent runs
    # started side by side would all take the same first core.
    pin_cores: bool = False

    def check(self, cfg: Any) -> None:
        for key in ("frame_skip", "obs_size", "frame_stack", "episode_tics", "probe_cell"):
            value = getattr(self, key)
            if value <= 0:
                raise ConfigError(f"config key 'vizdoom.{key}' must be positive, got {value}")
        height = int(self.resolution.split("x")[1])
        if not 16 <= self.obs_size <= height:
            raise ConfigError(
                f"config key 'vizdoom.obs_size': {self.obs_size} must lie between 16 (the "
                f"pixel encoders' smallest input) and the render's height ({height}, "
                "vizdoom.resolution)"
            )
        if self.probe_cell < 8:
            raise ConfigError(f"config key 'vizdoom.probe_cell': {self.probe_cell} map units is "
                              "finer than the map is drawn at; use 8 or more (e.g. 32)")

    def episode_steps(self, cfg: Any) -> int:
        if cfg.env.max_episode_steps is not None:
            return int(cfg.env.max_episode_steps)
        return -(-self.episode_tics // self.frame_skip)


@SUITES.register()
class VizDoomSuite(Suite):
    """MyWayHome's three difficulties (see the module docstring)."""

    name = "vizdoom"
    config_class = VizDoomConfig
    description = f"ViZDoom's MyWayHome maze from three starts, 42x42 grayscale; `{INSTALL}`"

    def ids(self, cfg: Any = None) -> list[str]:
        return list(VARIANTS)

    def check(self, cfg: Any) -> None:
        require_vizdoom()
        super().check(cfg)

    def pixels(self, cfg: Any) -> bool:
        return True

    def snapshot(self, cfg: Any) -> bool:
        return False  # a DoomGame cannot be pickled: a resume starts fresh episodes

    def _factory(self, cfg: Any, render_mode: str | None = None, core: int | None = None) -> Callable[[], gym.Env]:
        require_vizdoom()
        vz = cfg.vizdoom
        return partial(VizDoomEnv, split_env_id(cfg.env.id)[1], frame_skip=vz.frame_skip,
                       obs_size=vz.obs_size, frame_stack=vz.frame_stack,
                       max_episode_steps=vz.episode_steps(cfg), resolution=vz.resolution,
                       render_mode=render_mode, core=core)

    def make_vector_env(self, cfg: Any, num_envs: int, mode: str | None = None) -> gym.vector.VectorEnv:
        mode = mode or cfg.env.vectorization
        cores: list[int | None] = [None] * num_envs
        if cfg.vizdoom.pin_cores:
            cores = process_index(num_envs, mode, cfg.env.num_workers)
        return vectorize([self._factory(cfg, core=c) for c in cores], mode, cfg.env.num_workers)

    def make_env(self, cfg: Any, render_mode: str | None = None) -> gym.Env:
        return self._factory(cfg, render_mode)()

    def probe(self, cfg: Any, envs: gym.vector.VectorEnv) -> Probe | None:
        return make_probe(split_env_id(cfg.env.id)[1], cfg.vizdoom.probe_cell)
