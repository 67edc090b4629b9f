"""Runs made before the suites moved into packages (issue 43) still load and resume: their
pickled env states and saved imports name the old modules (``registry.MOVED_MODULES``)."""

from __future__ import annotations

import hashlib
import importlib
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from helpers import REPO, TESTS

from explab.config import Config, build_config
from explab.core.safe_pickle import UnsafePickleError, safe_loads
from explab.envs.minigrid.env import STATE_MODULES
from explab.registry import MOVED_MODULES, current_module, import_module
from explab.training import Trainer
from explab.training.checkpoint import load_checkpoint
from explab.training.trainer import CHECKPOINT

ROOT = REPO
PRE43 = TESTS / "data" / "pre43_minigrid"
# what data/pre43_minigrid/make.py trained with (at commit fce1382)
PRE43_OVERRIDES = ["env.id=minigrid:MiniGrid-SequentialRooms-v0", "minigrid.layout_seed=1", "env.num_envs=2",
                   "env.max_episode_steps=30", "ppo.num_steps=32", "ppo.epochs=1", "ppo.num_minibatches=2",
                   "model.hidden=[16]", "total_steps=256", "eval.every_steps=0", "checkpoint_every_steps=128",
                   "progress=false", "tensorboard=false", "keep_checkpoints=1"]


@pytest.mark.parametrize("old", sorted(MOVED_MODULES))
def test_an_old_module_path_imports_the_module_it_moved_to(old):
    assert importlib.import_module(old) is importlib.import_module(MOVED_MODULES[old])
    assert current_module(old) == MOVED_MODULES[old]


def test_old_user_imports_work_in_a_fresh_process_without_warnings():
    code = ("import warnings; warnings.simplefilter('error'); "
            "from explab.envs.vizdoom import VizDoomEnv, VizDoomSuite; "
            "from explab.envs.thesis_grids import IDS; from explab.envs.gym_suite import GymSuite; "
            "from explab.envs.minigrid import make_minigrid; from explab.envs.arm import ArmEnv; "
            "from explab.envs.lab3d import Lab3DEnv; "
            "assert VizDoomEnv.__module__ == 'explab.envs.doom.env', VizDoomEnv.__module__; print('ok')")
    out = subprocess.run([sys.executable, "-c", code], check=False, capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0 and out.stdout.strip() == "ok" and out.stderr == "", out.stderr


def test_a_saved_import_of_an_old_module_is_resolved_to_its_new_place():
    assert import_module("explab.envs.thesis_grids") == ["explab.envs.minigrid.thesis_grids"]


def test_an_old_name_of_a_denied_module_is_still_refused(tmp_path):
    target = tmp_path / "created"
    blob = b"\x80\x04" + b"".join(b"\x8c" + bytes([len(s)]) + s.encode()
                                  for s in ("explab.envs.envpool_backend", "EnvpoolMiniGrid")) \
        + b"\x93(" + b"\x8c" + bytes([len(str(target))]) + str(target).encode() + b"tR."
    with pytest.raises(UnsafePickleError, match="explab.envs.minigrid.envpool_backend.EnvpoolMiniGrid"):
        safe_loads(blob, STATE_MODULES)
    assert not target.exists()


def _digest(params: dict[str, torch.Tensor]) -> dict[str, str]:
    return {k: hashlib.sha256(v.detach().cpu().contiguous().numpy().tobytes()).hexdigest() for k, v in params.items()}


def test_a_minigrid_checkpoint_from_before_the_move_resumes_exactly(tmp_path):
    """The checkpoint was written by explab before issue 43, half way through a run on a
    thesis grid: its env states name ``explab.envs.thesis_grids`` and ``explab.envs.fast_obs``.
    Resumed here, the run ends with the weights the old explab's unbroken run ended with."""
    ck = load_checkpoint(PRE43 / "checkpoint.pt")
    assert ck["global_step"] == 128
    assert all(b"explab.envs.thesis_grids" in s and b"explab.envs.fast_obs" in s for s in ck["env_states"])
    cfg = build_config(overrides=[*PRE43_OVERRIDES, f"run_root={tmp_path}"])
    run_dir = tmp_path / "split"
    (run_dir / CHECKPOINT).parent.mkdir(parents=True)
    shutil.copy(PRE43 / "checkpoint.pt", run_dir / CHECKPOINT)
    with Trainer(cfg, run_dir=run_dir, resume=True) as resumed:
        assert resumed.global_step == 128
        resumed.train()
        params = {k: v.detach().clone() for k, v in resumed.policy.state_dict().items()}
    log = run_dir / "log.txt"  # no note of fresh episodes: the envs' states were restored
    assert not log.exists() or "fresh episodes" not in log.read_text()
    assert _digest(params) == json.loads((PRE43 / "policy_at_256.json").read_text())


def _archived_checkpoints() -> dict[str, Path]:
    """One committed archived checkpoint (docs/results) per suite that has one."""
    try:
        listed = subprocess.run(["git", "ls-files", "docs/results"], cwd=ROOT, capture_output=True, text=True,
                                check=True).stdout.split()
    except (OSError, subprocess.CalledProcessError):  # not a git checkout
        return {}
    found: dict[str, Path] = {}
    for rel in sorted(p for p in listed if p.endswith("/checkpoint.pt")):
        path = ROOT / rel
        if path.is_file() and path.stat().st_size > 1000:  # not a Git LFS pointer
            import yaml

            suite = yaml.safe_load((path.parent / "config.yaml").read_text())["env"]["id"].split(":")[0]
            found.setdefault(suite, path)
    return found


ARCHIVED = _archived_checkpoints()


@pytest.mark.parametrize("suite", sorted(ARCHIVED) or [pytest.param("none", marks=pytest.mark.skip("no archive"))])
def test_an_archived_checkpoint_of_each_suite_loads_and_acts(suite):
    if suite in ("vizdoom", "lab3d"):
        pytest.importorskip("vizdoom")
    import explab

    path = ARCHIVED[suite]
    agent = explab.load(path)
    cfg = Config.from_dict(load_checkpoint(path)["config"])
    assert agent.cfg.env.id == cfg.env.id and agent.step == load_checkpoint(path)["global_step"]
    space = agent.observation_space
    action, _ = agent.predict(np.zeros((2, *space.shape), dtype=space.dtype), deterministic=True)
    assert np.asarray(action).shape[0] == 2
