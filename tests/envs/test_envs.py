"""Vector environments: shapes, same-step autoreset with final observations, obs modes and the
picklable ``state`` that exact resume relies on."""

from __future__ import annotations

import pickle

import gymnasium as gym
import numpy as np
import pytest

from explab.config import Config
from explab.envs import make_vector_env
from explab.envs.minigrid import make_minigrid

EMPTY5 = "minigrid:MiniGrid-Empty-5x5-v0"
# Actions that never move the agent (left, right, pickup, drop, toggle, done): no episode can
# reach the goal, so every episode is truncated at max_episode_steps.
STILL = np.array([0, 1, 3, 4, 5, 6])


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_vector_env_reset_step_and_same_step_autoreset(mode):
    n, limit = 3, 10
    cfg = Config.for_env(id=EMPTY5, max_episode_steps=limit, num_envs=n)
    env = make_vector_env(cfg, mode=mode)
    expected_cls = gym.vector.AsyncVectorEnv if mode == "async" else gym.vector.SyncVectorEnv
    assert isinstance(env, expected_cls)
    refs = [make_minigrid("MiniGrid-Empty-5x5-v0", max_episode_steps=limit) for _ in range(n)]
    try:
        obs0, info = env.reset(seed=0)
        assert obs0.shape == (n, 7, 7, 3) and obs0.dtype == np.uint8
        assert np.asarray(info["agent_pos"]).shape == (n, 2)
        for i, ref in enumerate(refs):
            r_obs, r_info = ref.reset()
            np.testing.assert_array_equal(obs0[i], r_obs)
            np.testing.assert_array_equal(info["agent_pos"][i], r_info["agent_pos"])

        rng = np.random.default_rng(0)
        for k in range(1, limit + 1):
            # First step forward (moves the agent off its start cell), then random still actions.
            actions = np.full(n, 2) if k == 1 else rng.choice(STILL, size=n)
            obs, reward, term, trunc, info = env.step(actions)
            ref_out = [ref.step(int(a)) for ref, a in zip(refs, actions)]
            if k < limit:
                assert not (term | trunc).any()
                for i, (r_obs, *_rest, r_info) in enumerate(ref_out):
                    np.testing.assert_array_equal(obs[i], r_obs)
                    np.testing.assert_array_equal(info["agent_pos"][i], r_info["agent_pos"])
                continue
            # The done step: truncated, not terminated.
            assert trunc.all() and not term.any()
            assert (reward == 0).all()
            final = np.stack([np.asarray(f) for f in info["final_obs"]])
            for i, (r_obs, _r, r_term, r_trunc, r_info) in enumerate(ref_out):
                assert r_trunc and not r_term
                np.testing.assert_array_equal(final[i], r_obs)  # the true last observation
                np.testing.assert_array_equal(
                    info["final_info"]["agent_pos"][i], r_info["agent_pos"]
                )
                assert not info["final_info"]["is_success"][i]
            # The returned obs opens the next episode: identical to the first reset (fixed layout).
            np.testing.assert_array_equal(obs, obs0)
            np.testing.assert_array_equal(info["agent_pos"], np.ones((n, 2)))
            # ...and differs from the final one, so the two were really told apart.
            assert not np.array_equal(final, obs0)
    finally:
        env.close()


@pytest.mark.parametrize(
    "mode,tile,shape",
    [
        ("symbolic", 8, (7, 7, 3)),
        ("rgb", 8, (56, 56, 3)),
        ("full", 8, (8, 8, 3)),
        ("full_rgb", 8, (64, 64, 3)),
        ("full_rgb", 4, (32, 32, 3)),
    ],
)
def test_observation_modes(mode, tile, shape):
    env = make_vector_env(
        Config.for_env(id="minigrid:MiniGrid-Empty-8x8-v0", obs=mode, num_envs=2, tile_size=tile)
    )
    try:
        assert env.single_observation_space.shape == shape
        obs, info = env.reset(seed=0)
        assert obs.shape == (2, *shape) and obs.dtype == np.uint8
        if mode == "full":
            # The fully observed grid is indexed [x, y]: the agent (object index 10) is there.
            x, y = info["agent_pos"][0]
            assert obs[0, x, y, 0] == 10
            assert (obs[0, :, :, 0] == 10).sum() == 1
        if mode in ("rgb", "full_rgb"):
            assert obs.max() > 0  # real pixels, not an empty frame
    finally:
        env.close()


def test_full_obs_for_non_default_grid_size():
    env = make_minigrid("MiniGrid-Empty-6x6-v0", obs="full")
    assert env.reset()[0].shape == (6, 6, 3)
    env = make_minigrid("MiniGrid-Empty-6x6-v0", obs="full_rgb", tile_size=8)
    assert env.reset()[0].shape == (48, 48, 3)


def test_layout_seed_fixes_layout_and_none_varies_it():
    fixed = make_minigrid("MiniGrid-DoorKey-8x8-v0", layout_seed=1)
    a = fixed.reset(seed=5)[0]
    b = fixed.reset(seed=99)[0]
    np.testing.assert_array_equal(a, b)
    free = make_minigrid("MiniGrid-DoorKey-8x8-v0", layout_seed=None, obs="full")
    layouts = {free.reset(seed=s)[0].tobytes() for s in range(5)}
    assert len(layouts) > 1


def _run(env, actions):
    out = []
    for a in actions:
        obs, rew, term, trunc, _ = env.step(a)
        out.append((obs.copy(), rew.copy(), term.copy(), trunc.copy()))
    return out


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_state_roundtrip_mid_episode(mode):
    # Random layouts at every reset, so the restored copy must also carry the env's RNG.
    cfg = Config.for_env(
        id="minigrid:MiniGrid-DoorKey-5x5-v0", layout_seed=None, max_episode_steps=7, num_envs=2
    )
    rng = np.random.default_rng(1)
    warm = rng.integers(0, 7, size=(4, 2))
    actions = rng.integers(0, 7, size=(20, 2))  # spans several resets
    a = make_vector_env(cfg, mode=mode)
    b = make_vector_env(cfg, mode=mode)
    c = make_vector_env(cfg, mode=mode)
    try:
        a.reset(seed=0)
        _run(a, warm)  # mid-episode
        blobs = list(a.get_attr("state"))
        assert all(isinstance(s, bytes) for s in blobs)
        pickle.loads(blobs[0])  # a real pickle
        b.reset(seed=12345)
        b.set_attr("state", blobs)
        c.reset(seed=12345)
        ra, rb, rc = _run(a, actions), _run(b, actions), _run(c, actions)
        assert any(ta[2].any() or ta[3].any() for ta in ra)  # some episode ended on the way
        for (oa, wa, ta, ua), (ob, wb, tb, ub) in zip(ra, rb):
            np.testing.assert_array_equal(oa, ob)
            np.testing.assert_array_equal(wa, wb)
            np.testing.assert_array_equal(ta, tb)
            np.testing.assert_array_equal(ua, ub)
        # Without the restore the runs diverge, so the comparison above means something.
        assert any(not np.array_equal(x[0], y[0]) for x, y in zip(ra, rc))
    finally:
        for e in (a, b, c):
            e.close()


def test_adapter_state_property_single_env():
    env = make_minigrid("MiniGrid-DoorKey-5x5-v0", layout_seed=None, max_episode_steps=6)
    env.reset(seed=3)
    for a in (2, 1, 2):
        env.step(a)
    blob = env.state
    copy = make_minigrid("MiniGrid-DoorKey-5x5-v0", layout_seed=None, max_episode_steps=6)
    copy.reset(seed=0)
    copy.state = blob
    assert copy.unwrapped.step_count == env.unwrapped.step_count == 3
    for a in [0, 2, 2, 1, 2, 0, 2, 2, 1]:
        o1, r1, te1, tr1, i1 = env.step(a)
        o2, r2, te2, tr2, i2 = copy.step(a)
        np.testing.assert_array_equal(o1, o2)
        assert (r1, te1, tr1) == (r2, te2, tr2)
        np.testing.assert_array_equal(i1["agent_pos"], i2["agent_pos"])
        if te1 or tr1:
            np.testing.assert_array_equal(env.reset()[0], copy.reset()[0])


@pytest.mark.parametrize(
    "env_id,size", [("MiniGrid-FourRooms-v0", 19), ("MiniGrid-Empty-16x16-v0", 16)]
)
def test_full_symbolic_obs_on_large_grid_builds_policy_and_rnd(tmp_path, env_id, size):
    # ``full`` is a symbolic grid, not pixels, however large the grid is: the policy and RND
    # must build on it (today grids >= 16 cells are taken for images and the pixel CNN's
    # 4x4 kernel does not fit the 3x3 map its 8/4 first layer leaves).
    from explab.config import build_config
    from explab.training import Trainer

    cfg = build_config(
        overrides=[
            f"env.id=minigrid:{env_id}",
            "minigrid.obs=full",
            "env.num_envs=2",
            "ppo.num_steps=4",
            "ppo.num_minibatches=2",
            "intrinsic.method=rnd",
            "eval.num_envs=1",
            "progress=false",
            "tensorboard=false",
            f"run_root={tmp_path}",
        ]
    )
    with Trainer(cfg) as tr:
        assert tr.obs.shape == (2, size, size, 3)
        tr.collect()
        tr.learn(None)
