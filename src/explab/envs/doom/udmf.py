"""MyWayHome's map as its UDMF ``TEXTMAP`` draws it: the walls and MapSpots parsed, the
one-sided lines rasterised and the floor a player's centre can reach flood-filled, for the
exploration probe."""

from __future__ import annotations

import re
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from explab.envs.doom.wad import FIRST_SPOT, GOAL, NUM_SPOTS, VARIANTS, read_lumps, source_wad
from explab.envs.probe import PositionProbe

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
