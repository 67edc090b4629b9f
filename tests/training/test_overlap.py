"""overlap=true: the next rollout collected in a forked process while the learner trains on
this one (explab/training/overlap.py), with every env in a worker (vectorization=worker)."""

from __future__ import annotations

import csv
import os
import signal
import sys

import pytest

from explab.config import Config, build_config
from explab.errors import ConfigError
from explab.training import Trainer


def _children() -> set[int]:
    """This process's live children (zombies are gone for good), from /proc."""
    out = set()
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as fh:
                    fields = fh.read().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if fields[0] != "Z" and int(fields[1]) == os.getpid():
                out.add(int(entry))
    return out


def _cfg(tmp_path, name: str, *extra: str) -> Config:
    return build_config(overrides=[
        "algo=a2c", "env.id=minigrid:MiniGrid-Empty-5x5-v0", "env.num_envs=4", "a2c.num_steps=16",
        "env.vectorization=worker", "env.num_workers=1", "overlap=true", "total_steps=4096",
        "eval.every_steps=2048", "eval.episodes=4", "eval.num_envs=2", "checkpoint_every_steps=1024",
        "progress=false", "tensorboard=false", f"run_root={tmp_path}", f"name={name}", *extra])


def _rows(run_dir) -> list[dict[str, str]]:
    with open(run_dir / "metrics.csv") as fh:
        return list(csv.DictReader(fh))


@pytest.mark.parametrize("extra, match", [
    (["env.vectorization=sync"], "env.vectorization=worker"),
    (["algo=dqn"], "on-policy actor-critic"),
])
def test_overlap_refuses_what_it_cannot_run(tmp_path, extra, match):
    with pytest.raises(ConfigError, match=match):
        _cfg(tmp_path, "bad", *extra)


def test_an_overlap_run_learns_its_rollouts_once_each_and_is_the_same_twice(tmp_path):
    """Every update learns one rollout; the collector is gone after train(); and two runs
    with the same seed agree, bit for bit (the acting copy samples from its own generator)."""
    before = _children()
    finals = []
    for name in ("a", "b"):
        tr = Trainer(_cfg(tmp_path, name))
        try:
            tr.train()
            assert tr.update_idx == tr.num_updates == 64 and tr.global_step == 4096
            assert tr.collector is None and "eval/return" in tr.last_eval
            finals.append([p.detach().clone() for p in tr.learner.policy.parameters()])
        finally:
            tr.close()
        rows = _rows(tr.run_dir)
        assert len(rows) == 64 and int(rows[-1]["step"]) == 4096
        assert all(float(r["train/steps_per_s"]) > 0 for r in rows)
    for x, y in zip(*finals):
        assert bool((x == y).all())
    assert _children() <= before  # no collector, no env worker left


def test_the_lag_is_one_update(tmp_path, monkeypatch):
    """Rollout k + 1 is collected with the weights from before update k, not after it."""
    from explab.training import overlap

    seen: list[float] = []
    original = overlap.sync_weights

    def spy(actor, learner):
        original(actor, learner)
        seen.append(float(next(iter(learner.policy.parameters())).detach().sum()))

    monkeypatch.setattr("explab.training.trainer.sync_weights", spy)
    tr = Trainer(_cfg(tmp_path, "lag", "total_steps=512", "eval.every_steps=0", "checkpoint_every_steps=0"))
    try:
        tr.train()
    finally:
        tr.close()
    # one copy before the first (collected, then learned at once: no update to overlap with)
    # rollout and one before each overlapped update; the last update is drained
    assert len(seen) == tr.num_updates


def test_an_overlap_run_resumes_to_its_target(tmp_path):
    cfg = _cfg(tmp_path, "resume")
    tr = Trainer(cfg)
    try:
        tr.train(stop_at_step=2048)
        assert tr.global_step == 2048 and tr.collector is None
    finally:
        tr.close()
    tr = Trainer(cfg, run_dir=tr.run_dir, resume=True)
    try:
        tr.train()
        assert tr.global_step == 4096
    finally:
        tr.close()
    steps = [int(r["step"]) for r in _rows(tr.run_dir)]
    assert steps == sorted(steps) and steps[-1] == 4096 and len(set(steps)) == len(steps)


@pytest.mark.slow
def test_a2c_with_overlap_learns_cartpole(tmp_path):
    """The lag of one update leaves A2C learning: the cartpole-a2c settings pass the same
    threshold as without it (tests/test_learning.py)."""
    cfg = build_config(overrides=[
        "algo=a2c", "env.id=gym:CartPole-v1", "env.num_envs=8", "model.hidden=[64,64]",
        "env.vectorization=worker", "overlap=true", "total_steps=40000", "eval.every_steps=0",
        "eval.episodes=10", "eval.num_envs=5", "eval.deterministic=true", "progress=false",
        "tensorboard=false", "checkpoint_every_steps=0", f"run_root={tmp_path}", "name=cp"])
    tr = Trainer(cfg)
    try:
        assert tr.train()["eval/return"] > 120
    finally:
        tr.close()


@pytest.mark.parametrize("how", ["sigterm", "sigkill"])
def test_a_stopped_overlap_run_leaves_nothing_behind(tmp_path, how):
    """SIGTERM: the trainer saves and exits 143. SIGKILL: nothing is saved. Either way the
    collector and the env worker end with it."""
    from processes import DEADLINE_S, alive, descendants, finish, logged_rows, start, wait_for

    run = tmp_path / "runs" / "ov" / "seed_0"
    main = start([sys.executable, "-m", "explab.cli", "train", "env.id=minigrid:MiniGrid-Empty-5x5-v0",
                  "env.num_envs=4", "env.vectorization=worker", "overlap=true", "algo=a2c",
                  "total_steps=100000000", "eval.every_steps=0", "progress=false", "name=ov",
                  f"run_root={tmp_path / 'runs'}"], tmp_path)
    try:
        wait_for(lambda: logged_rows(run) >= 3, "the run's first rows", proc=main)
        kids = descendants(main.pid)
        assert len(kids) >= 2, "an env worker and a collector"
        if how == "sigkill":
            main.kill()
            finish(main)
        else:
            os.kill(main.pid, signal.SIGTERM)
            rc, out, err = finish(main)
            assert rc == 128 + signal.SIGTERM and "Traceback" not in err, (out, err)
            assert (run / "checkpoints" / "latest.pt").is_file()
        wait_for(lambda: not any(alive(p) for p in kids), "the collector and the worker to end",
                 deadline=DEADLINE_S)
    finally:
        if main.poll() is None:
            main.kill()


def test_a_sweep_resumes_a_cell_the_way_its_command_line_says(tmp_path, monkeypatch):
    """A sweep's `overlap=false env.vectorization=split` reach a resumed run as the config
    types them: the string 'false' from the command line turns overlap off (it was read as
    a true value, and the resume refused split envs with overlap)."""
    from explab.config import parse_overrides
    from explab.experiments.runners import run_cell
    from explab.training import trainer as trainer_module

    seen: list[Config] = []

    class Recording(trainer_module.Trainer):
        def __init__(self, cfg: Config, *args, **kwargs) -> None:
            seen.append(cfg)
            super().__init__(cfg, *args, **kwargs)

    cfg = _cfg(tmp_path, "cell")
    tr = Trainer(cfg)
    try:
        tr.train(stop_at_step=1024)
    finally:
        tr.close()
    data = {**cfg.to_dict(), **parse_overrides(["overlap=false", "total_steps=2048"])}
    data["env"] = {**data["env"], **parse_overrides(["env.vectorization=split"])["env"]}
    assert data["overlap"] == "false"  # as the command line gives it
    monkeypatch.setattr(trainer_module, "Trainer", Recording)
    result = run_cell(data, str(tr.run_dir), 1)
    assert result["step"] == 2048
    assert seen[-1].overlap is False and seen[-1].env.vectorization == "split"


def test_a_sweep_gives_an_overlap_run_one_torch_thread_and_others_every_core(tmp_path):
    from explab.config import parse_overrides
    from explab.envs import usable_cores
    from explab.experiments.sweep import _sequential_threads

    data = _cfg(tmp_path, "threads").to_dict()
    data.pop("torch_threads", None)
    assert _sequential_threads(data) == 1
    assert _sequential_threads({**data, **parse_overrides(["overlap=false"])}) == usable_cores()
    assert _sequential_threads({**data, **parse_overrides(["torch_threads=3"])}) == 3
