"""A MiniGrid layout for the exploration maps: reachable cells, start, goals and a top-down
picture of a grid. Both MiniGrid backends build their ``layout()`` with it (the Gymnasium
adapter from its env, envpool's from a debug state's decoded grid)."""

from __future__ import annotations

from collections import deque
from typing import Any

import numpy as np


def grid_layout(grid: Any, agent_pos: Any, tile_size: int = 16) -> dict[str, Any]:
    """The layout of minigrid ``Grid`` ``grid`` with the agent starting at ``agent_pos``: walls,
    start, goal and a top-down picture, for exploration maps."""
    from minigrid.core.world_object import Goal, Lava, Wall

    blocked = np.zeros((grid.width, grid.height), dtype=bool)
    goals = []
    for x in range(grid.width):
        for y in range(grid.height):
            cell = grid.get(x, y)
            blocked[x, y] = isinstance(cell, (Wall, Lava))
            if isinstance(cell, Goal):
                goals.append((x, y))
    # Cells reachable from the start when doors open and objects can be picked up.
    start = tuple(int(v) for v in agent_pos)
    reachable = np.zeros_like(blocked)
    reachable[start] = True
    frontier = deque([start])
    while frontier:
        x, y = frontier.popleft()
        for nx, ny in ((x + 1, y), (x - 1, y), (x, y + 1), (x, y - 1)):
            if 0 <= nx < grid.width and 0 <= ny < grid.height and not blocked[nx, ny] and not reachable[nx, ny]:
                reachable[nx, ny] = True
                frontier.append((nx, ny))
    image = grid.render(tile_size, agent_pos=(-1, -1), agent_dir=None)
    return {
        "reachable": reachable,
        "start": start,
        "goals": goals,
        "image": image,
        "tile_size": tile_size,
    }
