"""The thesis's own MiniGrid worlds: layouts as drawn, rewards as MiniGrid gives them, reachability,
snapshots through the safe unpickler, and a tiny training run on each id."""

from __future__ import annotations

import os
import subprocess
import sys
from collections import deque
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from minigrid.core.world_object import Door, Goal, Wall
from minigrid.minigrid_env import MiniGridEnv

from explab.config import Config, build_config
from explab.core.safe_pickle import safe_loads
from explab.envs import make_vector_env
from explab.envs.minigrid import make_minigrid, registered_ids
from explab.envs.minigrid.env import STATE_MODULES
from explab.envs.minigrid.thesis_grids import IDS
from explab.training.trainer import Trainer

SEQ, SPIRAL, N4 = "MiniGrid-SequentialRooms-v0", "MiniGrid-DoubleSpiral-v0", "MiniGrid-MultiRoom-N4-Pretrain-v0"
LEFT, RIGHT, FORWARD, TOGGLE = 0, 1, 2, 5
STEP = {0: (1, 0), 1: (0, 1), 2: (-1, 0), 3: (0, -1)}  # MiniGrid's agent_dir -> (dx, dy)


def shortest_actions(env: MiniGridEnv, target: tuple[int, int]) -> list[int]:
    """Fewest actions (left, right, forward, toggle) from the agent's pose to stand on ``target``.

    A breadth-first search over (cell, facing), opening closed unlocked doors on the way as
    MiniGrid does (toggle while facing it). Doors are assumed to stay as they are once opened,
    which holds for a plan that never closes one.
    """
    base = env.unwrapped
    grid = base.grid
    start = (tuple(int(v) for v in base.agent_pos), int(base.agent_dir), frozenset())
    prev: dict[Any, tuple[Any, int] | None] = {start: None}
    queue = deque([start])
    while queue:
        state = queue.popleft()
        pos, d, opened = state
        if pos == tuple(target):
            plan: list[int] = []
            while prev[state] is not None:
                state, action = prev[state]  # type: ignore[misc]
                plan.append(action)
            return plan[::-1]
        dx, dy = STEP[d]
        ahead = (pos[0] + dx, pos[1] + dy)
        cell = grid.get(*ahead) if 0 <= ahead[0] < grid.width and 0 <= ahead[1] < grid.height else Wall()
        moves: list[tuple[Any, int]] = [((pos, (d - 1) % 4, opened), 0), ((pos, (d + 1) % 4, opened), 1)]
        if cell is None or cell.can_overlap() or ahead in opened:
            moves.append(((ahead, d, opened), 2))
        elif isinstance(cell, Door) and not cell.is_locked:
            moves.append(((pos, d, opened | {ahead}), 5))
        for nxt, action in moves:
            if nxt not in prev:
                prev[nxt] = (state, action)
                queue.append(nxt)
    raise ValueError(f"{target} cannot be reached from {start[0]}")


def _kinds(grid) -> list[list[tuple[str | None, str | None, bool | None]]]:
    """Every cell as (type, colour, door open) so two grids compare by value."""
    out = []
    for x in range(grid.width):
        col = []
        for y in range(grid.height):
            c = grid.get(x, y)
            col.append((None, None, None) if c is None else (c.type, c.color, getattr(c, "is_open", None)))
        out.append(col)
    return out


def _components(mask: np.ndarray) -> int:
    seen = np.zeros_like(mask)
    count = 0
    for start in zip(*np.nonzero(mask)):
        if seen[start]:
            continue
        count += 1
        seen[start] = True
        queue = deque([start])
        while queue:
            x, y = queue.popleft()
            for n in ((x + 1, y), (x - 1, y), (x, y + 1), (x, y - 1)):
                if 0 <= n[0] < mask.shape[0] and 0 <= n[1] < mask.shape[1] and mask[n] and not seen[n]:
                    seen[n] = True
                    queue.append(n)
    return count


def _neighbours(mask: np.ndarray, x: int, y: int) -> int:
    return sum(
        bool(mask[n]) for n in ((x + 1, y), (x - 1, y), (x, y + 1), (x, y - 1))
        if 0 <= n[0] < mask.shape[0] and 0 <= n[1] < mask.shape[1]
    )


def test_ids_are_registered_and_listed_by_the_suite():
    ids = registered_ids()
    for env_id in IDS:
        assert env_id in ids and env_id in gym.registry
    # In a fresh process the suite's id list alone registers them (this file imported them).
    code = (
        "import sys; from explab.envs.minigrid import registered_ids; "
        "assert 'explab.envs.minigrid.thesis_grids' not in sys.modules; "
        f"assert set({sorted(IDS)!r}) <= set(registered_ids())"
    )
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    subprocess.run([sys.executable, "-c", code], check=True, env=env, timeout=60)


# ---------------------------------------------------------------------------- sequential rooms
def test_sequential_rooms_layout_is_fixed():
    env = gym.make(SEQ).unwrapped
    env.reset(seed=1)
    g = env.grid
    assert (g.width, g.height) == (16, 6) and env.max_steps == 4 * 16 * 6
    assert tuple(env.agent_pos) == (1, 1) and env.agent_dir == 0
    doors = {(5, 3), (10, 2)}
    for x in range(16):
        for y in range(6):
            c = g.get(x, y)
            if (x, y) in doors:
                assert isinstance(c, Door) and not c.is_open and not c.is_locked
            elif x in (0, 5, 10, 15) or y in (0, 5):
                assert isinstance(c, Wall), (x, y)
            elif (x, y) == (14, 4):
                assert isinstance(c, Goal)
            else:
                assert c is None, (x, y)
    assert [r[:2] for r in env.room_bounds()] == [(1, 1), (6, 1), (11, 1)]
    # The layout does not depend on the reset seed.
    first = _kinds(g)
    env.reset(seed=12345)
    assert _kinds(env.grid) == first and tuple(env.agent_pos) == (1, 1) and env.agent_dir == 0


def test_sequential_rooms_scripted_solution_gets_minigrid_reward():
    env = gym.make(SEQ).unwrapped
    env.reset(seed=1)
    # Through door 1 at (5, 3), door 2 at (10, 2), then down to the goal at (14, 4).
    plan = (
        [FORWARD] * 3 + [RIGHT] + [FORWARD] * 2 + [LEFT, TOGGLE] + [FORWARD] * 2
        + [FORWARD] * 3 + [LEFT, FORWARD, RIGHT, TOGGLE] + [FORWARD] * 2
        + [FORWARD] * 3 + [RIGHT] + [FORWARD] * 2
    )
    assert len(plan) == len(shortest_actions(env, (14, 4))) == 25
    for i, a in enumerate(plan, 1):
        _, reward, terminated, truncated, _ = env.step(a)
        if i < len(plan):
            assert reward == 0 and not terminated and not truncated
    assert terminated and not truncated
    assert reward == pytest.approx(1 - 0.9 * 25 / env.max_steps)
    assert tuple(env.agent_pos) == (14, 4)


# ------------------------------------------------------------------------------- double spiral
def test_double_spiral_masks_centres_and_reachability():
    adapter = make_minigrid(SPIRAL, layout_seed=1)
    adapter.reset()
    env = adapter.unwrapped
    left, right = env.spiral_cells
    assert left.shape == right.shape == (env.width, env.height) and left.dtype == bool
    assert not (left & right).any()
    start = tuple(int(v) for v in env.agent_pos)
    assert start == env.start_cell and not left[start] and not right[start]
    for mask, centre in zip((left, right), env.spiral_centres):
        assert mask.sum() == 49
        assert _components(mask) == 1
        # A 1-wide corridor: a simple path whose ends are the entrance and the centre.
        degrees = {c: _neighbours(mask, *c) for c in zip(*np.nonzero(mask))}
        assert set(degrees.values()) <= {1, 2}
        ends = [c for c, d in degrees.items() if d == 1]
        assert len(ends) == 2 and tuple(centre) in ends
        assert mask[centre]
        assert any(abs(e[0] - start[0]) + abs(e[1] - start[1]) == 1 for e in ends)  # entrance
    # Left is left of the start, right is right of it, mirror images of each other.
    assert np.nonzero(left)[0].max() < start[0] < np.nonzero(right)[0].min()
    np.testing.assert_array_equal(left[::-1], right)
    lay = adapter.layout()
    union = left | right
    union[start] = True
    np.testing.assert_array_equal(lay["reachable"], union)
    assert lay["goals"] == [] and lay["start"] == start
    assert lay["image"].shape == (env.height * 16, env.width * 16, 3)


def test_double_spiral_never_rewards_and_only_truncates():
    env = gym.make(SPIRAL).unwrapped
    env.reset(seed=3)
    rng = np.random.default_rng(0)
    for k in range(1, env.max_steps + 1):
        _, reward, terminated, truncated, _ = env.step(int(rng.integers(7)))
        assert reward == 0 and not terminated
        assert truncated == (k == env.max_steps)


@pytest.mark.parametrize("side", [0, 1])
def test_double_spiral_walk_reaches_each_centre(side):
    env = gym.make(SPIRAL).unwrapped
    env.reset(seed=1)
    centre = env.spiral_centres[side]
    plan = shortest_actions(env, centre)
    assert 2 * len(plan) <= env.max_steps  # an episode has room to get there and back
    for a in plan:
        _, reward, terminated, truncated, _ = env.step(a)
        assert reward == 0 and not terminated and not truncated
    assert tuple(env.agent_pos) == centre


# ---------------------------------------------------------------------------- N4 pre-training
def test_n4_pretrain_is_n6_seed1_cut_at_room_four():
    n6 = gym.make("MiniGrid-MultiRoom-N6-v0").unwrapped
    n6.reset(seed=1)
    adapter = make_minigrid(N4, layout_seed=1)
    adapter.reset()
    env = adapter.unwrapped
    assert (env.width, env.height) == (n6.width, n6.height) and env.max_steps == 80
    assert tuple(env.agent_pos) == tuple(n6.agent_pos) and env.agent_dir == n6.agent_dir
    door = tuple(int(v) for v in n6.rooms[3].exitDoorPos)  # N6's door from room 4 to room 5
    assert isinstance(n6.grid.get(*door), Door)
    assert env.sealed_door_pos == door and isinstance(env.grid.get(*door), Wall)
    goal = env.goal_position
    assert abs(goal[0] - door[0]) + abs(goal[1] - door[1]) == 1
    assert isinstance(env.grid.get(*goal), Goal)
    (x0, y0), (sx, sy) = n6.rooms[3].top, n6.rooms[3].size
    assert x0 < goal[0] < x0 + sx - 1 and y0 < goal[1] < y0 + sy - 1  # inside room 4
    # Rooms 1-4 (walls, doors, floor) are N6's, but for the sealed door and the goal.
    mine, theirs = _kinds(env.grid), _kinds(n6.grid)
    for room in n6.rooms[:4]:
        (rx, ry), (rw, rh) = room.top, room.size
        for x in range(rx, rx + rw):
            for y in range(ry, ry + rh):
                if (x, y) not in (door, goal):
                    assert mine[x][y] == theirs[x][y], (x, y)
    # Rooms 5 and 6 are gone: none of their cells (outside room 4's walls) is reachable or drawn.
    lay = adapter.layout()
    assert lay["goals"] == [goal] and lay["reachable"][goal]
    for room in n6.rooms[4:]:
        (rx, ry), (rw, rh) = room.top, room.size
        for x in range(rx, rx + rw):
            for y in range(ry, ry + rh):
                assert not lay["reachable"][x, y], (x, y)
                inside4 = x0 <= x < x0 + sx and y0 <= y < y0 + sy
                assert inside4 or env.grid.get(x, y) is None, (x, y)
    # Every N6 cell of rooms 1-4 that N6 can reach is reachable here.
    n6_reach = make_minigrid("MiniGrid-MultiRoom-N6-v0", layout_seed=1)
    n6_reach.reset()
    ref = n6_reach.layout()["reachable"]
    four = np.zeros_like(ref)
    for room in n6.rooms[:4]:
        (rx, ry), (rw, rh) = room.top, room.size
        four[rx : rx + rw, ry : ry + rh] = True
    four[door] = False
    np.testing.assert_array_equal(lay["reachable"], ref & four)
    # Other reset seeds give the same world.
    env.reset(seed=7)
    assert _kinds(env.grid) == mine and tuple(env.agent_pos) == tuple(n6.agent_pos)


def test_n4_pretrain_goal_is_reached_with_minigrid_reward():
    env = gym.make(N4).unwrapped
    env.reset(seed=1)
    plan = shortest_actions(env, env.goal_position)
    assert len(plan) < env.max_steps
    for a in plan:
        _, reward, terminated, truncated, _ = env.step(a)
    assert terminated and not truncated
    assert reward == pytest.approx(1 - 0.9 * len(plan) / env.max_steps)


# ---------------------------------------------------------------------------- through explab
@pytest.mark.parametrize("env_id", list(IDS))
def test_snapshot_roundtrip_through_the_safe_unpickler(env_id):
    env = make_minigrid(env_id, obs="rgb", layout_seed=1)
    obs, _ = env.reset()
    assert obs.shape == (56, 56, 3) and obs.max() > 0
    rng = np.random.default_rng(0)
    for a in rng.integers(0, 7, 15):
        env.step(int(a))
    copy = make_minigrid(env_id, obs="rgb", layout_seed=1)
    copy.reset()
    restored = safe_loads(env.state, STATE_MODULES)
    assert type(restored.unwrapped) is type(env.unwrapped)
    copy.state = env.state
    for a in rng.integers(0, 7, 30):
        o1, r1, t1, u1, i1 = env.step(int(a))
        o2, r2, t2, u2, i2 = copy.step(int(a))
        np.testing.assert_array_equal(o1, o2)
        assert (r1, t1, u1) == (r2, t2, u2)
        np.testing.assert_array_equal(i1["agent_pos"], i2["agent_pos"])


def test_layouts_are_sensible():
    seq = make_minigrid(SEQ, obs="rgb", layout_seed=1)
    seq.reset()
    lay = seq.layout()
    assert lay["start"] == (1, 1) and lay["goals"] == [(14, 4)]
    assert lay["reachable"].sum() == 3 * 16 + 2  # three 4x4 rooms and the two door cells
    assert lay["image"].shape == (6 * 16, 16 * 16, 3)


@pytest.mark.parametrize("env_id", list(IDS))
def test_each_id_trains_through_the_trainer(env_id, overrides, tmp_path):
    cfg = build_config(overrides=overrides(
        f"env.id=minigrid:{env_id}", "env.max_episode_steps=40", "algo=random",
        "minigrid.obs=rgb", "minigrid.layout_seed=1", "total_steps=256",
    ))
    with Trainer(cfg, run_dir=tmp_path / "run") as tr:
        result = tr.train()
        assert tr.visits is not None and tr.visits.coverage > 0
        base = gym.make(env_id).unwrapped
        assert tr.probe.shape == (base.width, base.height)  # the thesis world, not a default
        np.testing.assert_array_equal(tr.probe.reachable, tr.envs.call("layout")[0]["reachable"])
    assert result["eval/episodes"] == 2


@pytest.mark.parametrize("env_id", list(IDS))
def test_atlas_pixels_match_minigrids_renderer(env_id):
    # The suite paints rgb views from the symbolic one by default: same pixels on these worlds.
    venv = make_vector_env(Config.for_env(id=f"minigrid:{env_id}", num_envs=1, obs="rgb", layout_seed=1))
    ref = make_minigrid(env_id, obs="rgb", layout_seed=1)
    try:
        obs, _ = venv.reset(seed=0)
        np.testing.assert_array_equal(obs[0], ref.reset()[0])
        for a in np.random.default_rng(0).integers(0, 7, 100):
            obs, *_ = venv.step(np.array([a]))
            want, _, terminated, truncated, _ = ref.step(int(a))
            if terminated or truncated:  # the vector env resets on the same step
                want = ref.reset()[0]
            np.testing.assert_array_equal(obs[0], want)
    finally:
        venv.close()
