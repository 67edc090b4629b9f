"""Stopping with real signals, in subprocesses: SIGTERM and SIGHUP save and stop as Ctrl-C does,
no child outlives its parent, and a run directory takes one process at a time.

Every wait polls for a condition under a generous deadline, so a loaded machine only makes the
tests slower; none of them measures a time.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from helpers import TESTS
from processes import DEADLINE_S, alive, descendants, finish, logged_rows, start, wait_for

from explab.core import stopping
from explab.core.runlock import LOCK_NAME, RunLock, refuse_if_locked
from explab.errors import ExplabError

pytestmark = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs Linux's /proc")

EXPLAB = [sys.executable, "-m", "explab.cli"]
# A MiniGrid run that would go on for hours, its envs in this process and one worker, with
# no periodic checkpoints: a checkpoint found afterwards was written by the stop.
TRAIN = ["train", "env.id=minigrid:MiniGrid-Empty-5x5-v0", "env.num_envs=4", "env.vectorization=split",
         "env.num_workers=1", "ppo.num_steps=16", "model.hidden=[16]", "total_steps=100000000",
         "checkpoint_every_steps=0", "eval.episodes=0", "progress=false", "tensorboard=false",
         "torch_threads=1", "name=sig"]


@pytest.fixture()
def procs():
    """Started processes, each killed with its group at the end whatever the test did."""
    started: list[subprocess.Popen] = []
    yield started
    for proc in started:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()


# ------------------------------------------------------------------------------ in-process
def test_a_first_stop_signal_asks_a_second_stops_at_once():
    before = signal.getsignal(signal.SIGTERM)
    with stopping.GracefulStop() as stop:
        assert not stop.requested
        os.kill(os.getpid(), signal.SIGTERM)
        wait_for(lambda: stop.requested, "the handler")
        assert stop.signum == signal.SIGTERM and stop.stopped().saved
        with pytest.raises(stopping.Stopped) as second:
            os.kill(os.getpid(), signal.SIGHUP)
            wait_for(lambda: False, "the second signal to raise", deadline=30)
    assert second.value.signum == signal.SIGHUP and not second.value.saved
    assert isinstance(second.value, KeyboardInterrupt)  # every Ctrl-C path handles it
    assert signal.getsignal(signal.SIGTERM) is before
    assert stopping.exit_code(second.value) == 129 and stopping.stop_reason(second.value) == "stopped by SIGHUP"
    assert stopping.exit_code(stopping.Stopped(signal.SIGINT)) == 130
    assert stopping.stop_reason(stopping.Stopped(signal.SIGINT)) == "interrupted"


def test_a_stop_condition_counts_as_a_first_signal():
    flag: list[bool] = []
    stopping.add_stop_condition(lambda: bool(flag))
    try:
        with stopping.GracefulStop() as stop:
            assert not stop.requested
            flag.append(True)
            assert stop.requested and stop.signum is None
    finally:
        stopping._conditions.pop()


HOLD = textwrap.dedent("""
    import sys
    from explab.core.runlock import RunLock
    lock = RunLock(sys.argv[1]).acquire()
    print("held", flush=True)
    sys.stdin.read()  # until the test closes it, or kills this process
""")


def test_a_run_directory_takes_one_process_and_a_killed_holder_frees_it(tmp_path, procs):
    run = tmp_path / "run"
    holder = start([sys.executable, "-c", HOLD, str(run)], tmp_path)
    procs.append(holder)
    assert holder.stdout.readline().strip() == "held"
    with pytest.raises(ExplabError) as err:
        RunLock(run).acquire()
    assert f"'{run}' is in use by pid {holder.pid} on " in str(err.value)
    assert f"kill -TERM {holder.pid}" in str(err.value) and "\n" not in str(err.value)
    with pytest.raises(ExplabError, match="in use by"):
        refuse_if_locked(run)
    holder.kill()  # no stale lock: the kernel drops it with its holder
    holder.communicate()
    with RunLock(run), RunLock(run):  # re-entrant within a process
        assert (run / LOCK_NAME).read_text().startswith(f"pid {os.getpid()} on ")
    refuse_if_locked(run)


# ------------------------------------------------------------------------------- explab train
def test_sigterm_saves_stops_the_workers_and_frees_the_run(tmp_path, procs):
    """`kill -TERM` of the main process alone: the run saves, its env worker ends, it exits
    with one line and 143; meanwhile a second process is refused the run directory."""
    run = tmp_path / "runs" / "sig" / "seed_0"
    main = start([*EXPLAB, *TRAIN, f"run_root={tmp_path / 'runs'}"], tmp_path)
    procs.append(main)
    wait_for(lambda: logged_rows(run) >= 1, "the run's first metrics row", proc=main)
    workers = descendants(main.pid)
    assert workers, "split vectorization should have started a worker"

    second = subprocess.run([*EXPLAB, "train", "--resume", str(run)], check=False, cwd=tmp_path, capture_output=True,
                            text=True, timeout=DEADLINE_S)
    assert second.returncode == 2
    lines = second.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(
        f"explab: error: run directory '{run}' is in use by pid {main.pid} on "), second.stderr

    os.kill(main.pid, signal.SIGTERM)
    rc, out, err = finish(main)
    assert rc == 128 + signal.SIGTERM, (out, err)
    assert "Traceback" not in err, err
    assert out.splitlines()[-1] == f"stopped by SIGTERM; checkpoint saved. Resume with: explab train --resume {run}"
    assert (run / "checkpoints" / "latest.pt").is_file()
    wait_for(lambda: not any(alive(p) for p in workers), "the env worker to end")
    refuse_if_locked(run)


def test_a_killed_trainer_leaves_no_worker_behind(tmp_path, procs):
    """SIGKILL (the OOM killer, `kill -9`): nothing can be saved, but the env worker notices
    its parent's death and ends, and the run directory is free again."""
    run = tmp_path / "runs" / "sig" / "seed_0"
    main = start([*EXPLAB, *TRAIN, f"run_root={tmp_path / 'runs'}"], tmp_path)
    procs.append(main)
    wait_for(lambda: logged_rows(run) >= 1, "the run's first metrics row", proc=main)
    workers = descendants(main.pid)
    assert workers
    main.kill()
    finish(main)
    wait_for(lambda: not any(alive(p) for p in workers), "the orphaned env worker to end")
    refuse_if_locked(run)


# ------------------------------------------------------------------------------- explab sweep
SWEEP = textwrap.dedent("""
    import sys
    sys.path.insert(0, {tests!r})
    from helpers import tiny_study
    from explab.study import model as study
    from explab.cli import main

    if __name__ == "__main__":  # the pool's workers are spawned: they import this file too
        study.STUDIES["tiny"] = tiny_study
        main(["sweep", "tiny", "--seed", "0", "1", "--only", "short", "--root", {root!r}, "--jobs", "2",
              "--budget", "100000000", "--progress-every", "0", "checkpoint_every_steps=0"])
""")


def _sweep(tmp_path: Path, procs: list) -> tuple[subprocess.Popen, list[Path]]:
    from helpers import tiny_study

    root = tmp_path / "runs"
    script = tmp_path / "sweep.py"
    script.write_text(SWEEP.format(tests=str(TESTS), root=str(root)))
    parent = start([sys.executable, str(script)], tmp_path)
    procs.append(parent)
    study = tiny_study()
    runs = [study.run_dir(c, root) for c in study.cells(seeds=[0, 1], only=["short"])]
    # both pool workers in their training loops (a row logged), not still starting
    wait_for(lambda: sum(logged_rows(r) >= 1 for r in runs) >= 2, "two runs training side by side",
             proc=parent)
    return parent, runs


def test_sigterm_to_a_sweep_parent_alone_stops_and_saves_every_run(tmp_path, procs):
    parent, runs = _sweep(tmp_path, procs)
    children = descendants(parent.pid)
    training = [r for r in runs if logged_rows(r) >= 1]
    os.kill(parent.pid, signal.SIGTERM)
    rc, out, err = finish(parent)
    assert rc == 128 + signal.SIGTERM, (out, err)
    assert "Traceback" not in err, err
    assert out.splitlines()[-1].endswith("runs to resume: the same command resumes them from their checkpoints")
    assert all((r / "checkpoints" / "latest.pt").is_file() for r in training)
    wait_for(lambda: not any(alive(p) for p in children), "every pool worker to end")


def test_a_killed_sweep_parent_leaves_no_worker_behind(tmp_path, procs):
    """The pool workers notice the parent's death: each running run saves and its worker
    exits (no orphan trains on into its run directory)."""
    parent, runs = _sweep(tmp_path, procs)
    children = descendants(parent.pid)
    training = [r for r in runs if logged_rows(r) >= 1]
    parent.kill()
    _, _, err = finish(parent)
    wait_for(lambda: not any(alive(p) for p in children), "the orphaned pool workers to end")
    assert all((r / "checkpoints" / "latest.pt").is_file() for r in training), err[-6000:]
    for r in training:
        refuse_if_locked(r)


# ------------------------------------------------------------------------------------- ViZDoom
@pytest.mark.parametrize("how", ["group-sigterm", "sigkill"])
def test_vizdoom_split_run_leaves_no_engine_behind(tmp_path, procs, how):
    """SIGTERM to the whole process group (`timeout`, systemd, Slurm): the game engines and the
    env worker are shielded from it, the main process saves, closes them and exits. SIGKILL:
    nothing is saved, but the env worker and every engine (the main process's own, through
    its reaper) end too."""
    pytest.importorskip("vizdoom")
    run = tmp_path / "runs" / "doom" / "seed_0"
    main = start([*EXPLAB, "train", "vizdoom-a2c", "env.num_envs=4", "env.num_workers=1",
                  "total_steps=100000000", "checkpoint_every_steps=0", "eval.episodes=0", "progress=false",
                  "tensorboard=false", "torch_threads=1", "name=doom", f"run_root={tmp_path / 'runs'}"], tmp_path)
    procs.append(main)
    wait_for(lambda: logged_rows(run) >= 1, "the run's first metrics row", proc=main)
    children = descendants(main.pid)
    engines = [p for p in children if Path(f"/proc/{p}/comm").read_text().strip() == "vizdoom"]
    assert len(engines) == 4, children
    if how == "sigkill":
        main.kill()
        finish(main)
    else:
        os.killpg(main.pid, signal.SIGTERM)
        rc, out, err = finish(main)
        assert rc == 128 + signal.SIGTERM, (out, err)
        assert "Traceback" not in err, err
        assert out.splitlines()[-1].startswith("stopped by SIGTERM; checkpoint saved.")
        assert (run / "checkpoints" / "latest.pt").is_file()
    wait_for(lambda: not any(alive(p) for p in children), "the engines and the env worker to end")
