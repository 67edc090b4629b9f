"""benchmarks/diagnoses/lab3d_bonus_views.py on tiny lab3d runs: it reads an SGEM run's model, scores a
policy's episodes with it (the same bonuses as the model's own pass over the whole episode)
and draws frames; a run of another method as the model is one clear error."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
import torch

pytest.importorskip("vizdoom")
pytest.importorskip("labmaze")

from helpers import REPO

from explab.config import build_config
from explab.core.rollout import Transitions
from explab.errors import ExplabError
from explab.training import Trainer

BENCH = REPO / "benchmarks" / "diagnoses"
TINY_SGEM = ["intrinsic.sgem.lstm_hidden=16", "intrinsic.sgem.z_dim=4", "intrinsic.sgem.target_dim=8",
             "intrinsic.sgem.feature_dim=16", "intrinsic.sgem.encoder_hidden=[16]",
             "intrinsic.sgem.target_hidden=[16]", "intrinsic.sgem.action_embed=4",
             "intrinsic.sgem.decoder_hidden=[16]", "intrinsic.sgem.delta=3"]


@pytest.fixture()
def views(monkeypatch):
    monkeypatch.syspath_prepend(str(BENCH))
    import lab3d_bonus_views as module

    yield module
    sys.modules.pop("lab3d_bonus_views", None)


def _run(root: Path, name: str, method: str) -> Path:
    cfg = build_config(overrides=[
        "env.id=lab3d:ExploreGoalLocations-Small", "env.num_envs=2", "env.vectorization=sync",
        "algo=a2c", "model.core=lstm", "model.lstm_hidden=32", "total_steps=80", "a2c.num_steps=20",
        "eval.every_steps=0", "env.max_episode_steps=30", "lab3d.mazes_per_engine=2",
        "progress=false", "tensorboard=false", f"intrinsic.method={method}", "intrinsic.warmup_steps=10",
        f"run_root={root}", f"name={name}", *(TINY_SGEM if method == "sgem" else [])])
    trainer = Trainer(cfg)
    try:
        trainer.train()
    finally:
        trainer.close()
    return root / name / "seed_0"


def test_it_scores_a_policys_episodes_with_the_sgem_model_and_draws_them(views, tmp_path, monkeypatch, capsys):
    sgem, a2c = _run(tmp_path, "sgem", "sgem"), _run(tmp_path, "a2c", "none")
    model, cfg = views.sgem_model(str(sgem))
    # chunked as in training, the belief carried over: the model's pass over the whole episode
    # (with the bonus of the posterior's mean: the expected one draws its z per pass)
    model.cfg.bonus = "mean"
    g = torch.Generator().manual_seed(0)
    obs = torch.randint(0, 256, (51, 42, 42, 1), generator=g, dtype=torch.uint8)
    actions = torch.randint(0, 4, (50,), generator=g).tolist()
    chunked = views.bonuses(model, obs, actions)
    model.env_state = model.initial_state()
    starts = torch.zeros(50, 1)
    starts[0] = 1
    whole = model._pass(Transitions.from_next_obs(obs[:-1, None], obs[1:, None], actions=torch.tensor(actions)[:, None],
                                                  episode_starts=starts, dones=torch.zeros(50, 1)), sample=False)
    assert np.isnan(chunked[:2]).all()  # delta - 1 = 2 transitions without context
    np.testing.assert_allclose(chunked[2:], whole.bonus[2:, 0].numpy(), rtol=1e-4, atol=1e-5)
    assert (chunked[2:] > 0).all()
    model.cfg.bonus = cfg.intrinsic.sgem.bonus

    fig = tmp_path / "views.png"
    monkeypatch.setattr(sys, "argv", ["lab3d_bonus_views.py", str(sgem), str(sgem), str(a2c),
                                      "--episodes", "1", "--figure", str(fig)])
    views.main()
    rows = [line for line in capsys.readouterr().out.splitlines() if line.startswith(f"| {tmp_path}")]
    assert len(rows) == 2
    for row in rows:
        cells = [c.strip() for c in row.strip("|").split("|")]
        assert cells[1] == "80" and float(cells[3]) > 0  # the checkpoint's step, the bonus per step
    assert fig.stat().st_size > 5_000

    with pytest.raises(ExplabError, match="give an SGEM run"):
        views.sgem_model(str(a2c))
