"""Exploration probes: what maps a step to a cell of the first-visit and visit-count maps.

A probe turns each environment's step into a 2-D cell ``(x, y)``: MiniGrid's agent cell, or
two observation dimensions binned (MountainCar's position x velocity), or a 3-D world's (x, y)
position binned over its floor plan (ViZDoom). The visit tracker
counts cells; ``background()`` is what the heatmap is drawn over, saved with the maps.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

import numpy as np


class Probe(ABC):
    #: cells along x and y; the maps are indexed [x, y]
    shape: tuple[int, int]
    #: the cells coverage is taken over (None: all of them)
    reachable: np.ndarray | None = None

    @abstractmethod
    def cells(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        """``[N, 2]`` cells of every env after a step (or a reset)."""

    @abstractmethod
    def final_cells(self, info: dict[str, Any], idx: np.ndarray) -> np.ndarray:
        """``[len(idx), 2]`` cells where the episodes of envs ``idx`` ended."""

    @abstractmethod
    def background(self) -> dict[str, Any]:
        """Arrays saved beside the maps for the heatmap (a picture, or axes and labels)."""


class GridProbe(Probe):
    """Cells from ``info["agent_pos"]``; reachable cells and a picture from a layout dict."""

    def __init__(self, layout: dict[str, Any]) -> None:
        self.layout = layout
        self.reachable = layout["reachable"]
        self.shape = tuple(self.reachable.shape)

    def cells(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        return info["agent_pos"]

    def final_cells(self, info: dict[str, Any], idx: np.ndarray) -> np.ndarray:
        return info["final_info"]["agent_pos"][idx]

    def background(self) -> dict[str, Any]:
        lay = self.layout
        return {
            "image": lay["image"],
            "tile_size": lay["tile_size"],
            "start": np.asarray(lay["start"]),
            "goals": np.asarray(lay["goals"], dtype=np.int64).reshape(-1, 2),
            # the double spiral's two spirals (2, W, H) and centres (2, 2), for its page
            **{k: lay[k] for k in ("spiral_cells", "spiral_centres") if k in lay},
        }


class BinnedProbe(Probe):
    """Two observation dimensions, each cut into ``bins`` equal bins over ``[low, high]``."""

    def __init__(self, dims: tuple[int, int], low: tuple[float, float], high: tuple[float, float],
                 labels: tuple[str, str], bins: int = 40) -> None:
        self.dims = list(dims)
        self.low = np.asarray(low, dtype=np.float64)
        self.high = np.asarray(high, dtype=np.float64)
        self.labels = labels
        self.shape = (bins, bins)

    def _bin(self, obs: np.ndarray) -> np.ndarray:
        x = (np.asarray(obs, dtype=np.float64).reshape(len(obs), -1)[:, self.dims] - self.low)
        idx = np.floor(x / (self.high - self.low) * np.asarray(self.shape)).astype(np.int64)
        return np.clip(idx, 0, np.asarray(self.shape) - 1)

    def cells(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        return self._bin(obs)

    def final_cells(self, info: dict[str, Any], idx: np.ndarray) -> np.ndarray:
        return self._bin(np.stack([np.asarray(info["final_obs"][i]) for i in idx]))

    def background(self) -> dict[str, Any]:
        return {
            "extent": np.asarray([self.low[0], self.high[0], self.low[1], self.high[1]]),
            "labels": np.asarray(self.labels),
        }


class PositionProbe(Probe):
    """World positions (``info[key]``, ``[N, 2]``) in square cells of ``cell`` units from
    ``low``: a 3-D world's floor plan. ``extra`` goes into the background as it is (a
    ``plan`` picture of the map, ``spawns`` and ``goals`` in world units, say)."""

    def __init__(self, low: tuple[float, float], cell: float, shape: tuple[int, int],
                 reachable: np.ndarray | None = None, labels: tuple[str, str] = ("x", "y"),
                 key: str = "position", extra: dict[str, Any] | None = None) -> None:
        self.low = np.asarray(low, dtype=np.float64)
        self.cell = float(cell)
        self.shape = (int(shape[0]), int(shape[1]))
        self.reachable = reachable
        self.labels = labels
        self.key = key
        self.extra = dict(extra or {})

    def _bin(self, pos: np.ndarray) -> np.ndarray:
        idx = np.floor((np.asarray(pos, dtype=np.float64).reshape(-1, 2) - self.low) / self.cell)
        return np.clip(idx.astype(np.int64), 0, np.asarray(self.shape) - 1)

    def cells(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        return self._bin(info[self.key])

    def final_cells(self, info: dict[str, Any], idx: np.ndarray) -> np.ndarray:
        return self._bin(np.stack([np.asarray(info["final_info"][self.key][i]) for i in idx]))

    def background(self) -> dict[str, Any]:
        high = self.low + self.cell * np.asarray(self.shape)
        return {
            "extent": np.asarray([self.low[0], high[0], self.low[1], high[1]]),
            "labels": np.asarray(self.labels),
            **self.extra,
        }
