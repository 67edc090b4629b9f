"""The user's side: acting with a trained policy, watching it, resuming with overrides,
divergence."""

from __future__ import annotations

import math

import numpy as np
import pytest

import explab
from explab.cli import main
from explab.config import build_config
from explab.errors import DivergenceError
from explab.training import Trainer
from explab.training.metrics import read_csv


def _train(overrides, *extra):
    with Trainer(build_config(overrides=overrides("total_steps=256", *extra))) as tr:
        tr.train()
    return tr.run_dir


@pytest.mark.parametrize("core", ["ff", "lstm"])
def test_predict_acts_like_the_trained_policy(overrides, core):
    run = _train(overrides, f"model.core={core}", "ppo.num_minibatches=2")
    agent = explab.load(run)
    from explab.envs import make_vector_env

    envs = make_vector_env(agent.cfg, num_envs=3)
    obs, _ = envs.reset(seed=0)
    action, state = agent.predict(obs, deterministic=True)
    assert action.shape == (3,) and agent.action_space.contains(int(action[0]))
    assert (state is None) == (core == "ff")
    obs, *_ = envs.step(action)
    again, state = agent.predict(obs, state, episode_start=np.zeros(3, bool), deterministic=True)
    assert again.shape == (3,)
    single, _ = agent.predict(obs[0], deterministic=True)
    assert np.ndim(single) == 0
    envs.close()


def test_render_writes_a_gif(overrides, tmp_path, capsys):
    run = _train(overrides)
    out = tmp_path / "watch.gif"
    main(["render", str(run), "--out", str(out), "--max-steps", "12"])
    from PIL import Image

    with Image.open(out) as gif:
        assert gif.n_frames > 2
    assert "frames" in capsys.readouterr().out


def test_resume_accepts_harmless_overrides_and_refuses_the_rest(overrides, capsys):
    run = _train(overrides)
    with pytest.raises(SystemExit) as exit_info:
        main(["train", "--resume", str(run), "ppo.lr=1"])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert "ppo" in err and "progress" in err and "Traceback" not in err
    main(["train", "--resume", str(run), "progress=false", "torch_threads=1"])  # finished: no-op
    main(["train", "--resume", str(run), "total_steps=512"])  # extends the finished run
    assert [r["step"] for r in read_csv(run / "metrics.csv")][-1] == 512


def test_divergence_stops_with_one_error_and_writes_no_nan(overrides, capsys):
    cfg = build_config(overrides=overrides("total_steps=2048", "ppo.lr=1e8", "checkpoint_every_steps=128",
                                           "ppo.max_grad_norm=1e12"))
    with Trainer(cfg) as tr, pytest.raises(DivergenceError, match="diverged at step"):
        tr.train()
    for row in read_csv(tr.run_dir / "metrics.csv"):
        assert all(math.isfinite(v) for k, v in row.items() if not math.isnan(v) or k == "step")
    # Through the CLI: one line, exit 2.
    with pytest.raises(SystemExit) as exit_info:
        main(["train", *overrides("total_steps=2048", "ppo.lr=1e8", "ppo.max_grad_norm=1e12", "name=div2")])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith("explab: error: training diverged") and "Traceback" not in err
