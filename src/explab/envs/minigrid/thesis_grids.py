"""The RND thesis's own MiniGrid worlds (§3.2): sequential rooms, double spiral, N4 pre-training.

Importing this module registers three Gymnasium ids, so ``minigrid:<id>`` works wherever explab
takes a MiniGrid id (``explab.envs.minigrid.registered_ids`` and ``make_minigrid`` import it):

- ``MiniGrid-SequentialRooms-v0`` (Fig 3.1): three small rooms in a row behind closed doors.
- ``MiniGrid-DoubleSpiral-v0`` (Fig 3.4, §4.2.1): no reward; two spirals to probe detachment.
- ``MiniGrid-MultiRoom-N4-Pretrain-v0`` (Fig 3.5): the first four rooms of MultiRoom-N6 seed 1.

Every layout is fixed: it does not depend on the reset seed, so explab's ``layout_seed`` (which
resets each episode with one seed) and ``layout_seed=None`` give the same world. The classes
live here, under ``explab.envs``, so explab's safe unpickler admits their snapshots.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from minigrid.core.grid import Grid
from minigrid.core.mission import MissionSpace
from minigrid.core.world_object import Door, Goal, Wall
from minigrid.envs.multiroom import MultiRoom, MultiRoomEnv
from minigrid.minigrid_env import MiniGridEnv

Cell = tuple[int, int]

# MiniGrid's agent_dir: 0 east (+x), 1 south (+y), 2 west, 3 north.
EAST, SOUTH, WEST, NORTH = 0, 1, 2, 3
_STEP = {EAST: (1, 0), SOUTH: (0, 1), WEST: (-1, 0), NORTH: (0, -1)}


class SequentialRoomsEnv(MiniGridEnv):
    """Three rooms in a row, joined by closed (unlocked) doors; the goal is in the last room.

    The thesis's baseline sparse-reward task (§3.2.1, §4.1.1): the agent must open two doors
    and cross to the goal. With the default 4x4 interiors the grid is 16x6::

        ################
        #>...#....#....#
        #....#....D....#
        #....D....#....#
        #....#....#...G#
        ################

    ``max_steps`` defaults to 4 x width x height (384 for 16x6), MiniGrid Empty's rule for a
    grid of this size. The shortest solution is 25 actions (two doors to face, toggle and
    cross). MultiRoom's 20 per room (60) would leave a random agent next to no chance. At 384
    a uniformly random agent (7 actions) got through door one in 12% of episodes, door two in
    0.9% and to the goal in 0.2% (2 of 1040 episodes, ~400k steps; the first after ~195k):
    found within the thesis's 400k training steps, as its random baseline did (§4.1.1), but
    rare enough that repeatedly returning fast (reward near 1) has to be learned.
    """

    def __init__(
        self,
        room_size: int = 4,
        max_steps: int | None = None,
        **kwargs: Any,
    ) -> None:
        if room_size < 3:
            raise ValueError(f"room_size must be >= 3 (a door needs a cell either side), got {room_size}")
        self.room_size = room_size
        width, height = 3 * (room_size + 1) + 1, room_size + 2
        # Doors off the rooms' centre line, at different heights, so no room is crossed in a
        # straight line: the agent must turn to find each door.
        self.door_positions: tuple[Cell, Cell] = (
            (room_size + 1, 1 + (room_size + 1) // 2),
            (2 * (room_size + 1), room_size // 2),
        )
        self.agent_start_pos: Cell = (1, 1)
        self.agent_start_dir = EAST
        self.goal_position: Cell = (width - 2, height - 2)
        if max_steps is None:
            max_steps = 4 * width * height
        super().__init__(
            mission_space=MissionSpace(mission_func=self._gen_mission),
            width=width,
            height=height,
            max_steps=max_steps,
            **kwargs,
        )

    @staticmethod
    def _gen_mission() -> str:
        return "open the doors and get to the green goal square"

    def room_bounds(self) -> list[tuple[int, int, int, int]]:
        """Each room's interior as (x0, y0, x1, y1), inclusive, left to right."""
        s = self.room_size
        return [(1 + i * (s + 1), 1, i * (s + 1) + s, s) for i in range(3)]

    def _gen_grid(self, width: int, height: int) -> None:
        self.grid = Grid(width, height)
        self.grid.wall_rect(0, 0, width, height)
        for i in (1, 2):
            self.grid.vert_wall(i * (self.room_size + 1), 0, height)
        for (x, y), color in zip(self.door_positions, ("yellow", "blue")):
            self.put_obj(Door(color, is_open=False, is_locked=False), x, y)
        self.put_obj(Goal(), *self.goal_position)
        self.agent_pos = self.agent_start_pos
        self.agent_dir = self.agent_start_dir
        self.mission = self._gen_mission()


def _spiral(size: int) -> list[Cell]:
    """The cells of a 1-wide square spiral in a ``size`` x ``size`` block, entrance first.

    It enters at the block's top-right cell, runs west along the top, south down the left
    side, east along the bottom and winds on inward (anticlockwise as drawn, y down) with a
    wall between its turns, ending at its centre cell. Runs are size-1 three times, then pairs of
    size-3, size-5, ..., 2: each pair closes one ring and leaves one wall row/column.
    """
    runs = [size - 1] * 3
    n = size - 3
    while n > 0:
        runs += [n, n]
        n -= 2
    x, y = size - 1, 0
    cells = [(x, y)]
    for i, run in enumerate(runs):
        dx, dy = _STEP[(WEST, SOUTH, EAST, NORTH)[i % 4]]
        for _ in range(run):
            x, y = x + dx, y + dy
            cells.append((x, y))
    return cells


class DoubleSpiralEnv(MiniGridEnv):
    """No reward: two spirals either side of the start, to see whether a bonus detaches.

    The thesis's no-extrinsic-reward world (§3.2.2, §4.2.1). The agent starts on the single
    cell between the spirals; each spiral is a 1-cell-wide corridor winding inward to a
    centre cell. Fully exploring both means walking out of one spiral through cells already
    seen, which count- and prediction-based bonuses do not reward (the "detachment problem").
    With the default ``spiral_size=9`` the grid is 21x11; ``v`` is the start, facing south, so
    turning either way faces a spiral's entrance; L and R are the centres::

        #####################
        #.........v.........#
        #.#################.#
        #.#.......#.......#.#
        #.#.#####.#.#####.#.#
        #.#.#L..#.#.#..R#.#.#
        #.#.###.#.#.#.###.#.#
        #.#.....#.#.#.....#.#
        #.#######.#.#######.#
        #.........#.........#
        #####################

    Entering the left spiral the agent runs west along the top, down the left side to the
    bottom-left corner, and winds inward, as the thesis describes. Reward is always 0 and an
    episode never terminates: it is truncated at ``max_steps``. Each spiral has 49 cells; the
    shortest walk from the start to a centre is 58 actions (49 moves, 9 turns). ``max_steps``
    defaults to 4 per open cell (396 here: MiniGrid Empty's 4-per-cell rule, counted over the
    cells one can stand on), about 7x that walk: an episode can reach one centre, come back
    and reach the other (~175 actions) with slack, while a random walk rarely gets that deep.

    ``spiral_cells`` is (left, right), each a bool array of shape (width, height) indexed
    [x, y]; ``spiral_centres`` is ((x, y), (x, y)); ``start_cell`` belongs to neither.
    """

    def __init__(
        self,
        spiral_size: int = 9,
        max_steps: int | None = None,
        **kwargs: Any,
    ) -> None:
        if spiral_size < 5 or spiral_size % 2 == 0:
            raise ValueError(f"spiral_size must be odd and >= 5, got {spiral_size}")
        self.spiral_size = spiral_size
        width, height = 2 * spiral_size + 3, spiral_size + 2
        mid = spiral_size + 1
        left = np.zeros((width, height), dtype=bool)
        path = [(1 + x, 1 + y) for x, y in _spiral(spiral_size)]
        for c in path:
            left[c] = True
        right = left[::-1, :].copy()  # the mirror image about the middle column
        self.spiral_cells: tuple[np.ndarray, np.ndarray] = (left, right)
        cx, cy = path[-1]
        self.spiral_centres: tuple[Cell, Cell] = ((cx, cy), (width - 1 - cx, cy))
        self.start_cell: Cell = (mid, 1)
        self.agent_start_dir = SOUTH
        if max_steps is None:
            max_steps = 4 * (int(left.sum()) + int(right.sum()) + 1)
        super().__init__(
            mission_space=MissionSpace(mission_func=self._gen_mission),
            width=width,
            height=height,
            max_steps=max_steps,
            **kwargs,
        )

    @staticmethod
    def _gen_mission() -> str:
        return "explore"

    def _gen_grid(self, width: int, height: int) -> None:
        self.grid = Grid(width, height)
        open_cells = self.spiral_cells[0] | self.spiral_cells[1]
        open_cells[self.start_cell] = True
        for x in range(width):
            for y in range(height):
                if not open_cells[x, y]:
                    self.grid.set(x, y, Wall())
        self.agent_pos = self.start_cell
        self.agent_dir = self.agent_start_dir
        self.mission = self._gen_mission()


class MultiRoomN4PretrainEnv(MultiRoomEnv):
    """MultiRoom-N6 seed 1 cut to its first four rooms, goal in front of the door to room five.

    The thesis pre-trains on this (§3.2.3, Fig 3.5; §4.3.1) before MultiRoom-N6 seed 1: the
    goal sits on the cell of room four just inside the door to room five, so a policy that
    solves it walks straight to where the six-room task continues. That door is walled up
    and rooms five and six are not drawn; the rest of the 25x25 grid is empty as MultiRoom
    leaves it, and the agent starts on N6 seed 1's cell, facing its way. For N6 seed 1::

        ...#######...............
        ...#....v#...............
        ...#.....#####...........
        ...#.....D...#########...
        ...#.....#...#.......#...
        ...#######...D.......#...
        .........#####.......#...
        .............####D####...
        ...............#..#......
        ...............#..#......
        ...............#..#......
        ...............#..#......
        ...............#..#......
        ...............#G.#......
        ...............####......

    (N6 continues through a door at (16, 14).) The layout is drawn once, from
    ``MultiRoomEnv(6, 6).reset(seed=source_seed)``, and every reset rebuilds it whatever its
    seed: the reset seed only reseeds ``np_random``, which nothing here draws from. So
    explab's ``layout_seed=1``, any other seed and ``layout_seed=None`` all give this world.
    ``max_steps`` defaults to MultiRoom's 20 per room: 80.
    """

    def __init__(
        self,
        source_seed: int = 1,
        num_rooms: int = 4,
        max_steps: int | None = None,
        **kwargs: Any,
    ) -> None:
        source = MultiRoomEnv(minNumRooms=6, maxNumRooms=6)
        source.reset(seed=source_seed)
        if not 1 <= num_rooms < len(source.rooms):
            raise ValueError(f"num_rooms must be in 1..{len(source.rooms) - 1}, got {num_rooms}")
        self.source_seed = source_seed
        self.num_rooms = num_rooms
        self._source_grid = source.grid.copy()
        self._source_rooms = [
            MultiRoom(tuple(r.top), tuple(r.size), r.entryDoorPos, r.exitDoorPos) for r in source.rooms
        ]
        self._start: tuple[Cell, int] = (tuple(int(v) for v in source.agent_pos), int(source.agent_dir))
        last = self._source_rooms[num_rooms - 1]
        self.sealed_door_pos: Cell = tuple(int(v) for v in last.exitDoorPos)
        self.goal_position: Cell = _inside_neighbour(last, self.sealed_door_pos)
        super().__init__(
            minNumRooms=num_rooms,
            maxNumRooms=num_rooms,
            width=source.width,
            height=source.height,
            max_steps=20 * num_rooms if max_steps is None else max_steps,
            **kwargs,
        )
        source.close()

    def _gen_grid(self, width: int, height: int) -> None:
        # Drawn as MultiRoomEnv draws it (walls room by room, then each room's entry door),
        # from the source layout, stopping after room ``num_rooms``.
        rooms = [
            MultiRoom(r.top, r.size, r.entryDoorPos, r.exitDoorPos)
            for r in self._source_rooms[: self.num_rooms]
        ]
        rooms[-1].exitDoorPos = None
        self.rooms = rooms
        self.grid = Grid(width, height)
        for idx, room in enumerate(rooms):
            (x0, y0), (sx, sy) = room.top, room.size
            self.grid.wall_rect(int(x0), int(y0), int(sx), int(sy))
            if idx > 0:
                ex, ey = (int(v) for v in room.entryDoorPos)
                src = self._source_grid.get(ex, ey)
                assert isinstance(src, Door), (ex, ey, src)
                self.grid.set(ex, ey, Door(src.color))
        self.goal_pos = self.goal_position
        self.put_obj(Goal(), *self.goal_position)
        self.agent_pos, self.agent_dir = self._start
        self.mission = "traverse the rooms to get to the goal"


def _inside_neighbour(room: MultiRoom, door: Cell) -> Cell:
    """The one cell of ``room``'s interior next to a door in its wall."""
    (x0, y0), (sx, sy) = room.top, room.size
    for dx, dy in _STEP.values():
        x, y = door[0] + dx, door[1] + dy
        if x0 < x < x0 + sx - 1 and y0 < y < y0 + sy - 1:
            return (int(x), int(y))
    raise ValueError(f"{door} is not a door in the wall of the room at {room.top}")


IDS: dict[str, str] = {
    "MiniGrid-SequentialRooms-v0": f"{__name__}:SequentialRoomsEnv",
    "MiniGrid-DoubleSpiral-v0": f"{__name__}:DoubleSpiralEnv",
    "MiniGrid-MultiRoom-N4-Pretrain-v0": f"{__name__}:MultiRoomN4PretrainEnv",
}


def register() -> None:
    """Register the thesis ids with Gymnasium (once; importing this module does it)."""
    for env_id, entry_point in IDS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=entry_point)


register()
