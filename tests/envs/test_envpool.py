"""The EnvPool MiniGrid backend: Gymnasium MiniGrid's encoding, same-step autoreset (no
transition crosses an episode boundary), MiniGrid's rewards and terminations, layout and state."""

from __future__ import annotations

import time
import warnings

import numpy as np
import pytest

envpool = pytest.importorskip("envpool")

from explab.config import Config
from explab.envs import make_vector_env
from explab.envs.minigrid.envpool_backend import EnvpoolMiniGrid, layout_is_fixed, registered_ids

EMPTY5 = "MiniGrid-Empty-5x5-v0"
STILL = np.array([0, 1, 3, 4, 5, 6])  # actions that never move the agent
TO_GOAL_5x5 = [2, 2, 1, 2, 2]  # Empty-5x5: start (1, 1) facing east, goal (3, 3)


def make(name=EMPTY5, n=4, **kw):
    kw.setdefault("num_threads", 1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return EnvpoolMiniGrid(name, n, **kw)


def minigrid_reward(steps: int, max_steps: int) -> float:
    return 1 - 0.9 * steps / max_steps


def test_spaces_shapes_dtypes():
    env = make(n=3)
    try:
        assert env.single_observation_space.shape == (7, 7, 3)
        assert env.single_observation_space.dtype == np.uint8
        assert env.single_action_space.n == 7 and env.num_envs == 3
        obs, info = env.reset(seed=0)
        assert obs.shape == (3, 7, 7, 3) and obs.dtype == np.uint8
        assert info["agent_pos"].shape == (3, 2) and info["agent_pos"].dtype == np.int64
        obs, reward, term, trunc, info = env.step(np.zeros(3, dtype=np.int64))
        assert obs.shape == (3, 7, 7, 3) and obs.dtype == np.uint8
        assert reward.dtype == np.float64 and term.dtype == bool and trunc.dtype == bool
        assert info["agent_pos"].shape == (3, 2)
        assert EMPTY5 in registered_ids()
    finally:
        env.close()


@pytest.mark.parametrize(
    "name",
    [
        "MiniGrid-DoorKey-8x8-v0",
        "MiniGrid-KeyCorridorS3R1-v0",
        "MiniGrid-Unlock-v0",
        "MiniGrid-LavaGapS5-v0",
    ],
)
def test_image_encoding_matches_gymnasium_gen_obs(name):
    """For every state EnvPool visits, its image equals Gymnasium MiniGrid's gen_obs() of the
    same grid, agent and carried object: same indices, same [view_x, view_y, channel] order."""
    import gymnasium as gym
    import minigrid  # noqa: F401
    from minigrid.core.grid import Grid
    from minigrid.core.world_object import WorldObj

    pool = envpool.make(name, env_type="gymnasium", num_envs=1, seed=3, num_threads=1)
    ref = gym.make(name).unwrapped
    ref.reset(seed=0)
    rng = np.random.default_rng(0)
    obs, info = pool.reset()
    for _ in range(150):
        s = pool.debug_states()[0]
        arr = np.asarray(s.grid, dtype=np.uint8).reshape(s.width, s.height, 3)
        assert (ref.width, ref.height) == (s.width, s.height)
        ref.grid, _ = Grid.decode(arr)
        ref.agent_pos, ref.agent_dir = tuple(s.agent_pos), s.agent_dir
        carried = (s.carrying_type, s.carrying_color, s.carrying_state)
        ref.carrying = WorldObj.decode(*carried) if s.has_carrying else None
        np.testing.assert_array_equal(obs["image"][0], ref.gen_obs()["image"])
        assert tuple(info["agent_pos"][0]) == tuple(s.agent_pos)
        obs, _, term, trunc, info = pool.step(np.array([rng.integers(7)]))
        if term[0] or trunc[0]:
            obs, info = pool.reset(np.array([0], dtype=np.int32))
    pool.close()


def test_trajectories_match_gymnasium_backend_on_empty():
    """Empty-NxN has one layout in both backends, so random-action runs must agree step for
    step: obs, reward, terminated, truncated, positions, final obs and final info."""
    n, limit = 4, 12
    ep = make("MiniGrid-Empty-6x6-v0", n, max_episode_steps=limit)
    cfg = Config.for_env(id="minigrid:MiniGrid-Empty-6x6-v0", num_envs=n, max_episode_steps=limit)
    gy = make_vector_env(cfg)
    try:
        o1, i1 = ep.reset(seed=0)
        o2, i2 = gy.reset(seed=0)
        np.testing.assert_array_equal(o1, o2)
        np.testing.assert_array_equal(i1["agent_pos"], i2["agent_pos"])
        rng = np.random.default_rng(1)
        ends = successes = 0
        for _ in range(400):
            a = rng.choice([0, 1, 2, 2, 2], size=n)  # mostly forward, so goals get reached
            o1, r1, t1, u1, i1 = ep.step(a)
            o2, r2, t2, u2, i2 = gy.step(a)
            np.testing.assert_array_equal(o1, o2)
            np.testing.assert_allclose(r1, r2, atol=1e-6)
            np.testing.assert_array_equal(t1, t2)
            np.testing.assert_array_equal(u1, u2)
            np.testing.assert_array_equal(i1["agent_pos"], i2["agent_pos"])
            done = t1 | u1
            assert ("final_obs" in i1) == done.any()
            for i in np.flatnonzero(done):
                np.testing.assert_array_equal(i1["final_obs"][i], i2["final_obs"][i])
                f1, f2 = i1["final_info"], i2["final_info"]
                np.testing.assert_array_equal(f1["agent_pos"][i], f2["agent_pos"][i])
                assert f1["is_success"][i] == f2["is_success"][i]
                ends += 1
                successes += int(i1["final_info"]["is_success"][i])
        assert ends > 20 and 0 < successes < ends  # both kinds of episode end were compared
    finally:
        ep.close()
        gy.close()


def test_autoreset_is_hidden_with_still_actions():
    """With actions that never reach the goal every episode is truncated after exactly
    ``limit`` steps: EnvPool's own extra reset step would make that limit + 1."""
    n, limit = 3, 7
    env = make(n=n, max_episode_steps=limit)
    try:
        obs0, info0 = env.reset(seed=0)
        rng = np.random.default_rng(0)
        for t in range(1, 5 * limit + 1):
            obs, reward, term, trunc, info = env.step(rng.choice(STILL, size=n))
            assert not term.any() and (reward == 0).all()
            if t % limit:
                assert not trunc.any()
                continue
            assert trunc.all()
            # The returned obs opens the next episode; the true last one is in final_obs.
            np.testing.assert_array_equal(obs, obs0)
            np.testing.assert_array_equal(info["agent_pos"], info0["agent_pos"])
            assert info["_final_obs"].all() and not info["final_info"]["is_success"].any()
            # The step after a done is a real step from the reset state, not a masked reset:
            # forward from (1, 1) facing east reaches (2, 1).
            obs, reward, term, trunc, info = env.step(np.full(n, 2))
            np.testing.assert_array_equal(info["agent_pos"], np.tile([2, 1], (n, 1)))
            assert not (obs == obs0).all()
            break
    finally:
        env.close()


def test_no_transition_crosses_an_episode_boundary_with_random_actions():
    """Episode lengths add up to the steps taken, no episode is longer than the limit, each
    step after a done is a real step, and every success pays MiniGrid's formula."""
    n, limit, T = 4, 15, 600
    env = make(n=n, max_episode_steps=limit)
    try:
        env.reset(seed=0)
        rng = np.random.default_rng(2)
        length = np.zeros(n, dtype=np.int64)
        lengths = []
        after_done = np.zeros(n, dtype=bool)
        prev_pos = None
        for _ in range(T):
            a = rng.choice([0, 1, 2, 2], size=n)
            _, reward, term, trunc, info = env.step(a)
            length += 1
            if prev_pos is not None:
                moved_or_turned = (info["agent_pos"] != prev_pos).any(1) | (a != 2)
                # A forward step right after a reset from (1, 1) facing east always moves.
                assert ((a == 2) & after_done <= moved_or_turned).all()
            done = term | trunc
            assert (length <= limit).all()
            assert ((length == limit) <= trunc).all()  # truncated exactly at the limit
            for i in np.flatnonzero(term):
                if reward[i] > 0:
                    expected = minigrid_reward(int(length[i]), limit)
                    assert reward[i] == pytest.approx(expected, abs=1e-6)
                    assert info["final_info"]["is_success"][i]
            assert (reward[~done] == 0).all()
            for i in np.flatnonzero(done):
                assert tuple(info["agent_pos"][i]) == (1, 1)  # the next episode's start
                lengths.append(int(length[i]))
            length[done] = 0
            after_done = done
            prev_pos = info["agent_pos"].copy()
        assert sum(lengths) + int(length.sum()) == n * T
        assert len(lengths) > 20
    finally:
        env.close()


def test_reward_formula_and_goal_on_last_step():
    for limit in (50, 100, len(TO_GOAL_5x5)):
        env = make(n=1, max_episode_steps=limit if limit != 100 else None)
        try:
            env.reset(seed=0)
            for k, a in enumerate(TO_GOAL_5x5, 1):
                _, reward, term, trunc, info = env.step(np.array([a]))
                if k < len(TO_GOAL_5x5):
                    assert not (term | trunc).any() and reward[0] == 0
            assert reward[0] == pytest.approx(minigrid_reward(len(TO_GOAL_5x5), limit), abs=1e-6)
            assert term[0] and info["final_info"]["is_success"][0]
            # Reached on the last allowed step: terminated and truncated, as Gymnasium MiniGrid
            # reports it (EnvPool alone says truncated only).
            assert trunc[0] == (limit == len(TO_GOAL_5x5))
            assert tuple(info["final_info"]["agent_pos"][0]) == (3, 3)
            assert tuple(info["agent_pos"][0]) == (1, 1)
        finally:
            env.close()


def test_lava_on_last_step_is_terminated():
    name = "MiniGrid-LavaGapS5-v0"
    env = make(name, n=1, layout_seed=4)
    rng = np.random.default_rng(0)
    actions = []
    try:
        env.reset()
        for _ in range(10_000):
            actions.append(int(rng.integers(3)))
            _, reward, term, trunc, _ = env.step(np.array(actions[-1:]))
            if term[0] and reward[0] == 0:
                break
            if term[0] or trunc[0]:
                actions = []
        else:
            pytest.fail("no lava death in 10k random steps")
    finally:
        env.close()
    env = make(name, n=1, layout_seed=4, max_episode_steps=len(actions))
    try:
        env.reset()
        for a in actions:
            _, reward, term, trunc, info = env.step(np.array([a]))
        assert term[0] and trunc[0] and reward[0] == 0
        assert not info["final_info"]["is_success"][0]
    finally:
        env.close()


def test_layout_matches_gymnasium_backend_on_empty():
    ep = make(n=2)
    gy = make_vector_env(Config.for_env(id=f"minigrid:{EMPTY5}", num_envs=1))
    try:
        _, info = ep.reset(seed=0)
        gy.reset(seed=0)
        a, b = ep.call("layout")[0], gy.call("layout")[0]
        assert a["start"] == b["start"] == tuple(info["agent_pos"][0]) == (1, 1)
        assert a["goals"] == b["goals"] == [(3, 3)]
        np.testing.assert_array_equal(a["reachable"], b["reachable"])
        np.testing.assert_array_equal(a["image"], b["image"])
        assert a["tile_size"] == b["tile_size"]
        assert len(ep.call("layout")) == 2
    finally:
        ep.close()
        gy.close()


def test_layout_of_random_env_is_real():
    env = make("MiniGrid-DoorKey-8x8-v0", n=2, layout_seed=5)
    try:
        _, info = env.reset(seed=0)
        lay = env.call("layout")[0]
        assert lay["reachable"].shape == (8, 8) and lay["reachable"].dtype == bool
        assert lay["reachable"][lay["start"]] and lay["start"] == tuple(info["agent_pos"][0])
        assert len(lay["goals"]) == 1 and lay["reachable"][lay["goals"][0]]
        assert not lay["reachable"][0].any() and 10 < lay["reachable"].sum() < 36
        assert lay["image"].shape == (128, 128, 3) and lay["image"].any()
    finally:
        env.close()


def test_seeding_and_layout_seed():
    assert layout_is_fixed(EMPTY5) and not layout_is_fixed("MiniGrid-DoorKey-8x8-v0")
    rng_actions = np.random.default_rng(0).integers(7, size=(60, 3))

    def rollout(env, seed):
        out = [env.reset(seed=seed)[0]]
        out += [env.step(a)[0] for a in rng_actions]
        return np.stack(out)

    env = make("MiniGrid-DoorKey-8x8-v0", n=3, layout_seed=None)
    try:
        r1, r2, r3 = rollout(env, 7), rollout(env, 7), rollout(env, 8)
        np.testing.assert_array_equal(r1, r2)  # reset(seed=) is reproducible
        assert not np.array_equal(r1, r3)
        # env i is seeded seed + i, so the envs do not all start alike
        assert not (r1[0, 0] == r1[0, 1]).all() or not (r1[0, 1] == r1[0, 2]).all()
    finally:
        env.close()
    with pytest.warns(UserWarning, match="new layout every episode"):
        env = EnvpoolMiniGrid("MiniGrid-DoorKey-8x8-v0", 3, layout_seed=5, num_threads=1)
    try:
        assert not env.fixed_layout
        obs, _ = env.reset(seed=0)
        assert (obs == obs[0]).all()  # every env starts on the layout_seed layout
        np.testing.assert_array_equal(env.reset(seed=123)[0], obs)  # layout_seed wins over seed
    finally:
        env.close()


def test_state_is_not_snapshotted():
    env = make(n=2)
    try:
        env.reset(seed=0)
        assert env.get_attr("state") == (None, None)
        env.set_attr("state", [None, None])  # what a checkpoint of this backend holds: no-op
        with pytest.raises(ValueError, match="cannot restore"):
            env.set_attr("state", [b"x", b"y"])
        assert env.get_attr("max_steps") == (100, 100)
    finally:
        env.close()


def test_atlas_pixels_on_top():
    from explab.envs.minigrid.atlas import AtlasPixels

    env = AtlasPixels(make(n=2, max_episode_steps=3), tile_size=8)
    try:
        obs, _ = env.reset(seed=0)
        assert obs.shape == (2, 56, 56, 3)
        for _ in range(3):
            obs, _, _, trunc, info = env.step(np.zeros(2, dtype=np.int64))
        assert trunc.all() and info["final_obs"][0].shape == (56, 56, 3)
    finally:
        env.close()


def test_speed_vs_raw_envpool(capsys):
    n, T = 16, 1500
    acts = np.random.default_rng(0).integers(7, size=(T, n))
    raw = envpool.make(EMPTY5, env_type="gymnasium", num_envs=n, seed=0, num_threads=2)
    raw.reset()
    t = time.perf_counter()
    for a in acts:
        raw.step(a)
    raw_sps = n * T / (time.perf_counter() - t)
    raw.close()
    env = make(n=n, num_threads=2, layout_seed=None)
    env.reset(seed=0)
    t = time.perf_counter()
    for a in acts:
        env.step(a)
    sps = n * T / (time.perf_counter() - t)
    env.close()
    with capsys.disabled():
        print(f"\n[envpool {EMPTY5}, {n} envs, 2 threads] raw {raw_sps:,.0f} steps/s, "
              f"same-step wrapper {sps:,.0f} steps/s ({sps / raw_sps:.0%})")
