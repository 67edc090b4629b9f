"""explab.envs.minigrid.fast_obs: the same observations as minigrid's gen_obs, step by step."""

from __future__ import annotations

import copy
import pickle

import gymnasium as gym
import numpy as np
import pytest
from minigrid.core.world_object import Box, Door, Key
from minigrid.envs import EmptyEnv
from minigrid.minigrid_env import MiniGridEnv

from explab.core.safe_pickle import safe_loads
from explab.envs.minigrid.env import STATE_MODULES, _register, make_minigrid
from explab.envs.minigrid.fast_obs import FastGenObs, install_fast_obs

_register()


def _same(base: MiniGridEnv) -> None:
    """The installed gen_obs gives exactly what the class's (upstream) gen_obs gives."""
    want = type(base).gen_obs(base)
    got = base.gen_obs()
    assert list(got) == list(want) == ["image", "direction", "mission"]
    assert got["image"].dtype == want["image"].dtype == np.uint8
    assert got["image"].shape == want["image"].shape
    assert np.array_equal(got["image"], want["image"]), (base.agent_pos, base.agent_dir)
    assert got["direction"] == want["direction"] and got["mission"] == want["mission"]
    assert got["image"].flags.writeable and got["image"].flags.c_contiguous


def _act(base: MiniGridEnv, rng: np.random.Generator) -> int:
    """Random, but keen to open doors, pick things up and drop them, so the view changes."""
    a = base.actions
    front = base.grid.get(*base.front_pos)  # the agent is always inside the outer walls
    if isinstance(front, (Door, Box)) and rng.random() < 0.6:
        return int(a.toggle)
    if front is not None and front.can_pickup() and base.carrying is None and rng.random() < 0.6:
        return int(a.pickup)
    if base.carrying is not None and front is None and rng.random() < 0.05:
        return int(a.drop)
    return int(rng.choice([a.left, a.right, a.forward, a.forward, a.forward]))


def _run(env: gym.Env, steps: int, seeds: tuple[int, ...] = (0, 1, 2, 3)) -> dict[str, bool]:
    base = env.unwrapped
    assert isinstance(vars(base).get("gen_obs"), FastGenObs), "the fast gen_obs is not installed"
    rng = np.random.default_rng(0)
    saw = {"open door": False, "carrying": False}
    for seed in seeds:
        env.reset(seed=seed)
        _same(base)
    for _ in range(steps):
        *_, terminated, truncated, _ = env.step(_act(base, rng))
        _same(base)
        saw["carrying"] |= base.carrying is not None
        saw["open door"] |= any(isinstance(c, Door) and c.is_open for c in base.grid.grid)
        if terminated or truncated:
            env.reset(seed=int(rng.integers(1000)))
            _same(base)
    return saw


@pytest.mark.parametrize(
    "env_id,steps",
    [
        ("MiniGrid-SequentialRooms-v0", 300),
        ("MiniGrid-DoubleSpiral-v0", 300),
        ("MiniGrid-MultiRoom-N4-Pretrain-v0", 300),
        ("MiniGrid-MultiRoom-N6-v0", 300),
        ("MiniGrid-KeyCorridorS3R3-v0", 300),
        ("MiniGrid-DoorKey-8x8-v0", 1000),
        ("MiniGrid-LavaCrossingS9N1-v0", 200),
        ("MiniGrid-ObstructedMaze-1Dlhb-v0", 200),  # boxes holding keys, balls
        ("MiniGrid-Fetch-6x6-N2-v0", 150),  # see_through_walls=True
        ("BabyAI-GoToLocal-v0", 150),
    ],
)
def test_explab_envs_match_upstream(env_id, steps):
    env = make_minigrid(env_id, layout_seed=None)  # installs it, as in training
    saw = _run(env, steps)
    if env_id in ("MiniGrid-DoorKey-8x8-v0", "MiniGrid-KeyCorridorS3R3-v0"):
        assert saw == {"open door": True, "carrying": True}, saw


@pytest.mark.parametrize(
    "env_id,kwargs",
    [
        ("MiniGrid-DoorKey-8x8-v0", {"agent_view_size": 5}),
        ("MiniGrid-MultiRoom-N6-v0", {"agent_view_size": 9}),
        ("MiniGrid-KeyCorridorS3R3-v0", {"agent_view_size": 3}),
        ("MiniGrid-DoorKey-8x8-v0", {"see_through_walls": True}),
        ("MiniGrid-LavaGapS7-v0", {"agent_view_size": 11}),  # a view wider than the grid
    ],
)
def test_view_sizes_and_see_through_walls_match_upstream(env_id, kwargs):
    env = gym.make(env_id, **kwargs)
    assert install_fast_obs(env)
    _run(env, 200)


def test_carried_objects_and_the_agents_own_cell():
    """What the agent carries shows at its cell; an open door it stands on lets it see on."""
    env = gym.make("MiniGrid-Empty-8x8-v0")
    base = env.unwrapped
    base.see_through_walls = False  # Empty sees through walls; here the sweep matters
    install_fast_obs(env)
    env.reset(seed=0)
    for carried in (None, Key("yellow"), Box("green")):
        base.carrying = carried
        for pos in ((1, 1), (3, 3), (6, 6), (1, 6)):
            for d in range(4):
                base.agent_pos, base.agent_dir = pos, d
                base.grid.set(*pos, Door("red", is_open=True))
                _same(base)
                base.grid.set(*pos, None)
                _same(base)


def test_envs_that_override_gen_obs_keep_their_own():
    class Own(EmptyEnv):
        def gen_obs(self):
            return super().gen_obs()

    class OwnGrid(EmptyEnv):
        def gen_obs_grid(self, agent_view_size=None):
            return super().gen_obs_grid(agent_view_size)

    for cls in (Own, OwnGrid):
        env = cls()
        assert not install_fast_obs(env) and "gen_obs" not in vars(env)
    env = gym.make("CartPole-v1")
    assert not install_fast_obs(env)
    env = gym.make("MiniGrid-Empty-5x5-v0")
    assert install_fast_obs(env) and install_fast_obs(env)  # twice is once
    assert vars(env.unwrapped)["gen_obs"].env is env.unwrapped


def test_snapshot_round_trip_keeps_the_fast_obs_and_its_observations():
    env = make_minigrid("MiniGrid-SequentialRooms-v0", layout_seed=None)
    env.reset(seed=3)
    rng = np.random.default_rng(1)
    for _ in range(20):
        env.step(_act(env.unwrapped, rng))
    blob = env.state
    # what the allowlisted unpickler admits (the trainer checks every blob with it)
    restored = safe_loads(blob, STATE_MODULES)
    assert isinstance(vars(restored.unwrapped)["gen_obs"], FastGenObs)

    other = make_minigrid("MiniGrid-SequentialRooms-v0", layout_seed=None)
    other.reset(seed=99)
    other.state = blob
    fast = vars(other.env.unwrapped)["gen_obs"]
    assert isinstance(fast, FastGenObs) and fast.env is other.env.unwrapped is not env.env.unwrapped
    for _ in range(100):
        action = _act(env.unwrapped, rng)
        o1, r1, t1, u1, _ = env.step(action)
        o2, r2, t2, u2, _ = other.step(action)
        assert np.array_equal(o1, o2) and (r1, t1, u1) == (r2, t2, u2)
        _same(other.env.unwrapped)
        if t1 or u1:
            assert np.array_equal(env.reset()[0], other.reset()[0])
    # a deep copy (as some wrappers and tools make) is bound to the copy, not the original
    clone = copy.deepcopy(other.env)
    assert vars(clone.unwrapped)["gen_obs"].env is clone.unwrapped


def test_a_state_saved_without_the_fast_obs_gets_it_on_restore():
    env = make_minigrid("MiniGrid-DoorKey-8x8-v0", layout_seed=None)
    env.reset(seed=2)
    del env.env.unwrapped.gen_obs  # as a snapshot from before fast_obs was
    blob = pickle.dumps(env.env)
    assert b"FastGenObs" not in blob
    other = make_minigrid("MiniGrid-DoorKey-8x8-v0", layout_seed=None)
    other.state = blob
    assert isinstance(vars(other.env.unwrapped)["gen_obs"], FastGenObs)
    assert np.array_equal(other.step(2)[0], env.step(2)[0])
