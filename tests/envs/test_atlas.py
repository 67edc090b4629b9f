"""Tile-atlas rendering: the pixels painted in a batch from symbolic views equal minigrid's own
``RGBImgPartialObsWrapper`` / ``RGBImgObsWrapper`` pixels, and the vector wrapper converts
``obs`` and ``info["final_obs"]``."""

from __future__ import annotations

import time
from functools import partial

import gymnasium as gym
import minigrid  # noqa: F401  (registers the ids)
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv
from minigrid.wrappers import FullyObsWrapper, RGBImgObsWrapper, RGBImgPartialObsWrapper

from explab.envs.minigrid import make_minigrid
from explab.envs.minigrid.atlas import AtlasPixels, TileAtlas

TILE = 8


@pytest.fixture(scope="module")
def atlas() -> TileAtlas:
    return TileAtlas(TILE)


def _step_towards(u, targets: set[tuple[int, int]]) -> int | None:
    """The action that brings the agent one move closer to facing one of ``targets`` (BFS over
    the cells it can enter); 'toggle' (5) once it faces one; None when none is reachable."""
    front = tuple(int(v) for v in u.front_pos)
    if front in targets:
        return 5
    start = tuple(int(v) for v in u.agent_pos)
    prev = {start: None}
    queue, goal = [start], None
    while queue and goal is None:
        nxt = []
        for x, y in queue:
            for d, (dx, dy) in enumerate(((1, 0), (0, 1), (-1, 0), (0, -1))):
                c = (x + dx, y + dy)
                if c in targets:
                    goal = ((x, y), d)
                    break
                if c in prev or not (0 <= c[0] < u.width and 0 <= c[1] < u.height):
                    continue
                cell = u.grid.get(*c)
                if cell is None or (cell.can_overlap() and cell.type != "lava"):
                    prev[c] = (x, y)
                    nxt.append(c)
            if goal is not None:
                break
        queue = nxt
    if goal is None:
        return None
    cell, need = goal
    if cell != start:  # walk back to the first move
        while prev[cell] != start:
            cell = prev[cell]
        need = ((1, 0), (0, 1), (-1, 0), (0, -1)).index((cell[0] - start[0], cell[1] - start[1]))
    if need == u.agent_dir:
        return 2
    return 1 if (need - u.agent_dir) % 4 == 1 else 0


def _action(u, rng) -> int:
    """Partly random, partly purposeful: fetch keys, balls and boxes, open doors and boxes,
    drop things again, so that carrying, open doors, opened boxes and occlusion changes all
    occur within a few hundred steps."""
    if rng.random() < 0.2:
        return int(rng.integers(7))
    carrying = u.carrying
    if carrying is not None and carrying.type != "key" and rng.random() < 0.15:
        return 4  # drop
    front = u.grid.get(*u.front_pos)
    if carrying is None and front is not None and front.type in ("key", "ball", "box"):
        return 3 if front.type != "box" or rng.random() < 0.5 else 5  # pick up, or open a box

    def cells(keep) -> set[tuple[int, int]]:
        return {
            (i % u.width, i // u.width)
            for i, o in enumerate(u.grid.grid)
            if o is not None and keep(o)
        }

    closed = cells(lambda o: o.type == "door" and not o.is_open and not o.is_locked)
    if carrying is None:
        a = _step_towards(u, cells(lambda o: o.type in ("key", "ball", "box")))
        a = 3 if a == 5 else a
    else:
        a = _step_towards(u, cells(lambda o: o.type == "door" and o.is_locked) | closed)
    if a is None:  # nothing in reach: open the doors that need no key
        a = _step_towards(u, closed)
    return int(rng.choice([0, 1, 2, 2, 2])) if a is None else a


def _rollout(env_id: str, steps: int, seed: int = 0, **kwargs):
    """Step one env with both minigrid pixel wrappers attached to the same base env and return,
    per step, the symbolic partial view, RGBImgPartialObsWrapper's pixels, FullyObsWrapper's
    view, RGBImgObsWrapper's pixels and whether the agent stands on an empty cell."""
    base = gym.make(env_id, **kwargs)
    pov, full, full_rgb = (
        RGBImgPartialObsWrapper(base, tile_size=TILE),
        FullyObsWrapper(base),
        RGBImgObsWrapper(base, tile_size=TILE),
    )
    u = base.unwrapped
    rng = np.random.default_rng(seed)
    obs, _ = base.reset(seed=seed)
    out: dict[str, list] = {k: [] for k in ("sym", "rgb", "full", "full_rgb", "on_empty")}

    def record(obs) -> None:
        out["sym"].append(obs["image"])
        out["rgb"].append(pov.observation(obs)["image"])
        out["full"].append(full.observation(obs)["image"])
        out["full_rgb"].append(full_rgb.observation(obs)["image"])
        out["on_empty"].append(u.grid.get(*u.agent_pos) is None)

    episode = 0
    for _ in range(steps):
        record(obs)
        obs, _r, term, trunc, _ = base.step(_action(u, rng))
        if term or trunc:  # keep the last frame too: it is what info["final_obs"] holds
            record(obs)
            episode += 1
            obs, _ = base.reset(seed=seed + 1000 * episode)
    res = {k: np.stack(v) for k, v in out.items()}
    res["params"] = (u.agent_view_size, u.see_through_walls, u.highlight)
    base.close()
    return res


def _features(sym: np.ndarray) -> set[str]:
    """What the symbolic partial views show, to check a rollout covered the interesting cases."""
    v = sym.shape[1]
    t, s = sym[..., 0], sym[..., 2]
    feats = set()
    if (sym[:, v // 2, v - 1, 0] != 1).any():
        feats.add("carrying")
    if ((t == 4) & (s == 0)).any():
        feats.add("open_door")
    if ((t == 4) & (s == 1)).any():
        feats.add("closed_door")
    if ((t == 4) & (s == 2)).any():
        feats.add("locked_door")
    for name, idx in (("unseen", 0), ("key", 5), ("ball", 6), ("box", 7), ("goal", 8), ("lava", 9)):
        if (t == idx).any():
            feats.add(name)
    return feats


CASES = {
    "MiniGrid-DoorKey-8x8-v0": {"carrying", "open_door", "locked_door", "key", "unseen"},
    "MiniGrid-KeyCorridorS3R3-v0": {"carrying", "open_door", "locked_door", "key", "ball"},
    "MiniGrid-LavaCrossingS9N1-v0": {"lava", "unseen"},
    "MiniGrid-MultiRoom-N4-S5-v1": {"open_door", "closed_door", "unseen"},
    "MiniGrid-Dynamic-Obstacles-8x8-v0": {"ball", "goal"},
    "MiniGrid-BlockedUnlockPickup-v0": {"carrying", "ball", "key", "locked_door"},
    "MiniGrid-UnlockPickup-v0": {"carrying", "box", "key", "open_door"},
    "MiniGrid-ObstructedMaze-1Dlhb-v0": {"carrying", "box", "ball", "key", "locked_door"},
    "MiniGrid-Fetch-8x8-N3-v0": {"carrying", "key", "ball"},
}


@pytest.mark.parametrize("env_id", list(CASES))
def test_partial_and_full_views_match_minigrid(atlas, env_id):
    ro = _rollout(env_id, steps=250, max_steps=80)
    missing = CASES[env_id] - _features(ro["sym"])
    assert not missing, f"the rollout never showed {missing}; the test would not cover them"

    pixels = atlas.render_partial(ro["sym"])
    assert pixels.shape == ro["rgb"].shape and pixels.dtype == np.uint8
    bad = [i for i in range(len(pixels)) if not np.array_equal(pixels[i], ro["rgb"][i])]
    assert not bad, f"partial view differs at steps {bad[:10]}"

    avs, stw, hl = ro["params"]
    full = atlas.render_full(ro["full"], agent_view_size=avs, see_through_walls=stw, highlight=hl)
    assert full.shape == ro["full_rgb"].shape
    pos, _ = TileAtlas.agent_pose(ro["full"])
    for i in range(len(full)):
        if ro["on_empty"][i]:
            assert np.array_equal(full[i], ro["full_rgb"][i]), f"full view differs at step {i}"
        else:
            # Documented limit: the tile under the agent is not in the full symbolic view.
            x, y = pos[i] * TILE
            a, b = full[i].copy(), ro["full_rgb"][i].copy()
            a[y : y + TILE, x : x + TILE] = b[y : y + TILE, x : x + TILE] = 0
            assert np.array_equal(a, b), f"full view differs outside the agent tile at step {i}"


@pytest.mark.parametrize("tile_size,view", [(5, 5), (6, 9)])
def test_other_tile_and_view_sizes(tile_size, view):
    base = gym.make("MiniGrid-DoorKey-8x8-v0", agent_view_size=view)
    pov = RGBImgPartialObsWrapper(base, tile_size=tile_size)
    at = TileAtlas(tile_size)
    rng = np.random.default_rng(1)
    obs, _ = base.reset(seed=3)
    for _ in range(60):
        assert obs["image"].shape == (view, view, 3)
        ref = pov.observation(obs)["image"]
        assert np.array_equal(at.render_partial(obs["image"]), ref)  # single view, no batch
        obs, _r, term, trunc, _ = base.step(_action(base.unwrapped, rng))
        if term or trunc:
            obs, _ = base.reset()


def test_putnext_carrying_reset_obs_is_painted_like_minigrid(atlas):
    """BabyAI-PutNext*Carrying-v0's reset observation predated the object put in the agent's
    hands (minigrid's pixel wrapper rendered the state after it); minigrid 3.3.0 deprecated
    v0 for v1, whose reset observation shows the carried object. The atlas paints it exactly
    as minigrid's wrapper does, at the reset and at every step after."""
    base = gym.make("BabyAI-PutNextS5N2Carrying-v1")
    pov = RGBImgPartialObsWrapper(base, tile_size=TILE)
    obs, _ = base.reset(seed=0)
    u = base.unwrapped
    assert u.carrying is not None and tuple(obs["image"][3, 6]) != (1, 0, 0)  # current, not stale
    assert np.array_equal(atlas.render_partial(obs["image"]), pov.observation(obs)["image"])
    rng = np.random.default_rng(0)
    for _ in range(10):
        obs, *_ = base.step(int(rng.integers(3)))
        assert np.array_equal(atlas.render_partial(obs["image"]), pov.observation(obs)["image"])


def _vec(env_id: str, obs: str, n: int, limit: int) -> SyncVectorEnv:
    fn = partial(make_minigrid, env_id, obs=obs, layout_seed=None, max_episode_steps=limit)
    return SyncVectorEnv([fn] * n, autoreset_mode=AutoresetMode.SAME_STEP)


@pytest.mark.parametrize(
    "env_id,sym,rgb,view,actions",
    [
        # Random actions: episodes end by truncation and by reaching the goal.
        ("MiniGrid-DoorKey-5x5-v0", "symbolic", "rgb", "partial", np.arange(7)),
        # Turning in place only: the agent stays on its (empty) start cell, where the full
        # view is exact, and every episode is truncated.
        ("MiniGrid-DoorKey-5x5-v0", "full", "full_rgb", "full", np.array([0, 1])),
    ],
)
def test_vector_wrapper_converts_obs_and_final_obs(env_id, sym, rgb, view, actions):
    n, limit = 3, 9
    env = AtlasPixels(_vec(env_id, sym, n, limit), tile_size=TILE, view=view)
    ref = _vec(env_id, rgb, n, limit)
    assert env.single_observation_space == ref.single_observation_space
    assert env.observation_space.shape == (n, *ref.single_observation_space.shape)
    assert env.num_envs == n and env.single_action_space == ref.single_action_space
    try:
        obs, info = env.reset(seed=5)
        r_obs, r_info = ref.reset(seed=5)
        assert np.array_equal(obs, r_obs)
        np.testing.assert_array_equal(info["agent_pos"], r_info["agent_pos"])
        rng = np.random.default_rng(0)
        dones = 0
        for _ in range(3 * limit):
            a = rng.choice(actions, size=n)
            obs, rew, term, trunc, info = env.step(a)
            r_obs, r_rew, r_term, r_trunc, r_info = ref.step(a)
            assert obs.shape == (n, *env.single_observation_space.shape) and obs.dtype == np.uint8
            assert np.array_equal(obs, r_obs)
            np.testing.assert_array_equal(rew, r_rew)
            np.testing.assert_array_equal(term, r_term)
            np.testing.assert_array_equal(trunc, r_trunc)
            assert ("final_obs" in info) == ("final_obs" in r_info)
            if "final_obs" in info:
                np.testing.assert_array_equal(info["_final_obs"], r_info["_final_obs"])
                for i in range(n):
                    if r_info["_final_obs"][i]:
                        dones += 1
                        assert info["final_obs"][i].shape == env.single_observation_space.shape
                        assert np.array_equal(info["final_obs"][i], r_info["final_obs"][i])
                    else:
                        assert info["final_obs"][i] is None
                np.testing.assert_array_equal(
                    info["final_info"]["agent_pos"], r_info["final_info"]["agent_pos"]
                )
        assert dones >= n
        # The trainer's pass-throughs reach the sub-environments.
        assert len(env.call("layout")) == n
        states = env.get_attr("state")
        env.set_attr("state", list(states))
        assert env.get_attr("agent_view_size") == (7,) * n
    finally:
        env.close()
        ref.close()


def test_speed_batch_atlas_vs_minigrid_renderer(atlas, capsys):
    n = 64
    envs = [gym.make("MiniGrid-DoorKey-8x8-v0") for _ in range(n)]
    rng = np.random.default_rng(0)
    for i, e in enumerate(envs):
        e.reset(seed=i)
        for _ in range(int(rng.integers(0, 30))):
            e.step(_action(e.unwrapped, rng))
    us = [e.unwrapped for e in envs]
    sym = np.stack([u.gen_obs()["image"] for u in us])

    def best(fn, reps=5):
        times = []
        for _ in range(reps):
            t0 = time.perf_counter()
            out = fn()
            times.append(time.perf_counter() - t0)
        return min(times), out

    t_mg, ref = best(lambda: np.stack([u.get_frame(tile_size=TILE, agent_pov=True) for u in us]))
    t_at, pix = best(lambda: atlas.render_partial(sym))
    assert np.array_equal(pix, ref)
    with capsys.disabled():
        print(
            f"\n[atlas speed] {n} partial views at tile {TILE}: minigrid get_pov_render "
            f"{t_mg * 1e3:.2f} ms, atlas batch {t_at * 1e3:.3f} ms, {t_mg / t_at:.0f}x faster"
        )
    for e in envs:
        e.close()
