"""Crafted checkpoints and env states are refused before any of their code runs."""

from __future__ import annotations

import os
import pickle
import struct

import numpy as np
import pytest
import torch

from explab.cli import main
from explab.core.safe_pickle import UnsafePickleError, safe_loads
from explab.envs.minigrid import make_minigrid
from explab.envs.minigrid.env import STATE_MODULES
from explab.errors import CheckpointError, ExplabError
from explab.training.checkpoint import FORMAT_VERSION, load_checkpoint, save_checkpoint


class RunsCommand:
    """What an attacker pickles: unpickling it calls ``os.system(command)``."""

    def __init__(self, command: str) -> None:
        self.command = command

    def __reduce__(self):
        return (os.system, (self.command,))


def _crafted_checkpoint(path, marker) -> None:
    torch.save({"format_version": FORMAT_VERSION, "global_step": 1, "x": RunsCommand(f"touch {marker}")}, path)


def test_crafted_file_really_runs_code_through_plain_pickle(tmp_path):
    """The attack the tests below refuse is real: torch.load without weights_only runs it."""
    path, marker = tmp_path / "evil.pt", tmp_path / "ran"
    _crafted_checkpoint(path, marker)
    torch.load(path, weights_only=False)
    assert marker.exists()


def test_load_checkpoint_refuses_a_crafted_file(tmp_path):
    path, marker = tmp_path / "crafted.pt", tmp_path / "ran"
    _crafted_checkpoint(path, marker)
    with pytest.raises(CheckpointError) as info:
        load_checkpoint(path)
    assert str(path) in str(info.value)
    assert "not a safe explab checkpoint" in str(info.value)
    assert "system" in str(info.value)  # names what it asked for
    assert not marker.exists()


def test_crafted_latest_in_a_run_dir_is_refused(tmp_path):
    path, marker = tmp_path / "run" / "checkpoints" / "latest.pt", tmp_path / "ran"
    path.parent.mkdir(parents=True)
    _crafted_checkpoint(path, marker)
    with pytest.raises(CheckpointError, match="not a safe explab checkpoint"):
        load_checkpoint(path)
    assert not marker.exists()


def test_cli_eval_refuses_a_crafted_file(tmp_path, capsys):
    path, marker = tmp_path / "crafted.pt", tmp_path / "ran"
    _crafted_checkpoint(path, marker)
    with pytest.raises(SystemExit) as info:
        main(["eval", str(path), "--episodes", "1"])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert "not a safe explab checkpoint" in err and str(path) in err
    assert not marker.exists()


def test_checkpoint_of_the_old_pickled_numpy_format_is_refused(tmp_path):
    path = tmp_path / "old.pt"
    torch.save({"format_version": 1, "global_step": 1, "visits": np.zeros(3)}, path)
    with pytest.raises(CheckpointError, match="not a safe explab checkpoint"):
        load_checkpoint(path)


# ----------------------------------------------------------------------------- env states
def _op_str(text: str) -> bytes:
    raw = text.encode()
    return b"\x8c" + bytes([len(raw)]) if len(raw) < 256 else b"X" + struct.pack("<I", len(raw))


def _s(text: str) -> bytes:
    return _op_str(text) + text.encode()


def _call(module: str, name: str, *args: str, then: bytes = b"") -> bytes:
    """Protocol-4 opcodes for ``module.name(*args)`` (string args), optionally followed by
    ``then`` (more args + REDUCE, to call the result)."""
    body = _s(module) + _s(name) + b"\x93" + b"(" + b"".join(_s(a) for a in args) + b"tR"
    return b"\x80\x04" + body + then + b"."


def _gadgets(marker) -> dict[str, bytes]:
    cmd = f"touch {marker}"
    return {
        # the plain attack: os.system
        "os.system": pickle.dumps(RunsCommand(cmd)),
        # under an allowed prefix, reached through a module's own ``import os``
        "via an import": _call("minigrid.envs.babyai.core.verifier", "os.system", cmd),
        # a function under an allowed prefix that returns os.system for the next call
        "via a function": _call(
            "gymnasium.envs.registration", "load_env_creator", "os:system", then=b"(" + _s(cmd) + b"tR"
        ),
        # numpy.testing execs a string
        "via exec": b"\x80\x04" + _s("numpy.testing._private.utils") + _s("runstring") + b"\x93"
        + b"(" + _s(f"import os; os.system({cmd!r})") + b"}tR.",
        # a class in an allowed package, defined elsewhere (builtins), through an attribute
        "getattr": _call("builtins", "getattr", "os", "system"),
    }


@pytest.mark.parametrize("kind", list(_gadgets("x")))
def test_crafted_env_state_is_refused(tmp_path, kind):
    marker = tmp_path / "ran"
    blob = _gadgets(marker)[kind]
    if kind != "getattr":  # each gadget does run under plain pickle (so the refusal matters)
        pickle.loads(blob)
        assert marker.exists(), kind
        marker.unlink()

    with pytest.raises(UnsafePickleError) as info:
        safe_loads(blob, STATE_MODULES)
    assert isinstance(info.value, CheckpointError) and isinstance(info.value, ExplabError)
    assert "refused to unpickle global" in str(info.value)

    env = make_minigrid("MiniGrid-Empty-5x5-v0")
    before = env.env
    with pytest.raises(CheckpointError):
        env.state = blob
    assert env.env is before
    assert not marker.exists()


def test_refusal_names_the_global(tmp_path):
    blob = pickle.dumps(RunsCommand(f"touch {tmp_path / 'ran'}"))
    with pytest.raises(UnsafePickleError, match=r"'(posix|nt)\.system'"):
        safe_loads(blob, STATE_MODULES)


@pytest.mark.parametrize(
    "module,name",
    [("numpy", "memmap"), ("gymnasium.vector", "SyncVectorEnv"), ("explab.envs.workers", "SplitVectorEnv")],
)
def test_side_effect_classes_under_allowed_prefixes_are_refused(tmp_path, module, name):
    target = tmp_path / "created"
    with pytest.raises(UnsafePickleError, match=f"'{module}.{name}'"):
        safe_loads(_call(module, name, str(target)), STATE_MODULES)
    assert not target.exists()


def test_damaged_env_state_is_a_checkpoint_error():
    env = make_minigrid("MiniGrid-Empty-5x5-v0")
    env.reset(seed=0)
    with pytest.raises(CheckpointError, match="corrupt"):
        env.state = env.state[:-20]


@pytest.mark.parametrize(
    "env_id,obs",
    [
        ("MiniGrid-DoorKey-5x5-v0", "symbolic"),
        ("MiniGrid-MultiRoom-N4-S5-v1", "full"),
        ("MiniGrid-KeyCorridorS3R3-v0", "rgb"),
        ("BabyAI-GoToLocal-v0", "full_rgb"),
    ],
)
def test_real_env_state_round_trips(env_id, obs):
    env = make_minigrid(env_id, obs=obs, layout_seed=None)
    env.reset(seed=3)
    rng = np.random.default_rng(0)
    for _ in range(4):
        env.step(int(rng.integers(env.action_space.n)))

    other = make_minigrid(env_id, obs=obs, layout_seed=None)
    other.reset(seed=12345)  # a different episode, until the state is restored

    def where(e) -> tuple:
        base = e.env.unwrapped
        return base.grid.encode().tobytes(), tuple(base.agent_pos), base.agent_dir, base.step_count

    assert where(other) != where(env)
    other.state = env.state
    assert where(other) == where(env)
    assert other.env is not env.env

    for _ in range(30):
        action = int(rng.integers(env.action_space.n))
        o1, r1, term1, trunc1, i1 = env.step(action)
        o2, r2, term2, trunc2, i2 = other.step(action)
        assert np.array_equal(o1, o2) and (r1, term1, trunc1) == (r2, term2, trunc2)
        assert np.array_equal(i1["agent_pos"], i2["agent_pos"])
        if term1 or trunc1:
            # the episode RNG was restored too: the next layouts match
            assert np.array_equal(env.reset()[0], other.reset()[0])


def test_env_state_in_a_checkpoint_round_trips(tmp_path):
    """Env blobs travel inside a checkpoint (bytes through weights_only) unchanged."""
    env = make_minigrid("MiniGrid-DoorKey-5x5-v0", layout_seed=None)
    env.reset(seed=5)
    save_checkpoint(tmp_path / "latest.pt", {"global_step": 1, "env_states": [env.state]})
    blob = load_checkpoint(tmp_path / "latest.pt")["env_states"][0]
    assert blob == env.state
    other = make_minigrid("MiniGrid-DoorKey-5x5-v0", layout_seed=None)
    other.state = blob
    assert np.array_equal(other.step(2)[0], env.step(2)[0])


def test_trainer_resume_refuses_a_crafted_env_state(tmp_path, overrides):
    from explab.config import build_config
    from explab.training import Trainer
    from explab.training.trainer import CHECKPOINT

    cfg = build_config(overrides=overrides("total_steps=128", "ppo.epochs=1"))
    run_dir = tmp_path / "run"
    with Trainer(cfg, run_dir=run_dir) as tr:
        tr.train()
    ck = load_checkpoint(run_dir / CHECKPOINT)
    marker = tmp_path / "ran"
    ck["env_states"][1] = pickle.dumps(RunsCommand(f"touch {marker}"))
    save_checkpoint(run_dir / CHECKPOINT, ck)
    with pytest.raises(CheckpointError, match="refused to unpickle global"):
        Trainer(cfg, run_dir=run_dir, resume=True)
    assert not marker.exists()
