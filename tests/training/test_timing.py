"""timing.json: a run's wall time in training and the share its evaluations took, carried
across a resume, and said at the end of the run (issue 46, item 6: a quick version of a study
spent most of its time evaluating, and nothing said so)."""

from __future__ import annotations

import csv
import json

from helpers import trained

from explab.config import build_config
from explab.training.timing import TIMING, RunClock, read_timing


def _cfg(total: int, tmp_path):
    return build_config({
        "env": {"id": "minigrid:MiniGrid-Empty-5x5-v0", "num_envs": 2}, "algo": "ppo",
        "ppo": {"num_steps": 16, "epochs": 1, "num_minibatches": 1}, "total_steps": total,
        "eval": {"every_steps": 64, "episodes": 2, "num_envs": 2},
        "checkpoint_every_steps": 64, "progress": False, "tensorboard": False,
        "run_root": str(tmp_path)})


def test_a_run_records_its_evaluations_share_and_a_resume_carries_it_on(tmp_path):
    run = tmp_path / "run"
    trained(_cfg(256, tmp_path), run, stop_at=128)
    first = read_timing(run)
    with open(run / "eval.csv") as f:
        evals = len(list(csv.DictReader(f)))
    assert first.evaluations == evals == 2  # at 64 and 128
    assert 0 < first.evaluation_s < first.wall_s
    trained(_cfg(256, tmp_path), run, resume=True)
    done = read_timing(run)
    assert done.evaluations == 4 and done.wall_s > first.wall_s and done.evaluation_s > first.evaluation_s
    assert 0 < done.evaluation_share < 1
    last = (run / "log.txt").read_text().splitlines()[-1]
    assert "trained to step 256" in last and f"{100 * done.evaluation_share:.0f} % of it in 4 evaluation(s)" in last


def test_an_unreadable_timing_is_zeros_and_a_new_run_starts_its_clock_at_zero(tmp_path):
    (tmp_path / TIMING).write_text("{not json")
    assert read_timing(tmp_path).wall_s == 0.0 and read_timing(tmp_path / "none").evaluations == 0
    (tmp_path / TIMING).write_text(json.dumps({"wall_s": 50.0, "evaluation_s": 5.0, "evaluations": 3}))
    assert read_timing(tmp_path).evaluation_share == 0.1
    clock = RunClock(tmp_path, carry=False)
    clock.start()
    with clock.evaluation():
        pass
    clock.stop()
    clock.save()
    t = read_timing(tmp_path)
    assert t.evaluations == 1 and t.wall_s < 50.0  # not carried on from the old file
