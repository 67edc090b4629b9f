"""benchmarks/peers/peers.py end to end at a tiny budget: both modes, the CleanRL-style pair and the
limit (Stable-Baselines3 and rllte are not in the dev install, so their rows are skipped), and
the classic-control cases (against Stable-Baselines3 where it is installed)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parent.parent / "benchmarks" / "peers"


@pytest.fixture()
def peers(monkeypatch):
    monkeypatch.syspath_prepend(str(BENCH))
    import peers as module

    yield module
    for name in ("peers", "cleanrl_rnd", "classic_peers"):
        sys.modules.pop(name, None)


def test_peers_runs_both_modes_and_reports_ratios_and_the_limit(peers, tmp_path, monkeypatch):
    monkeypatch.setattr(peers, "sb3_available", lambda: False)
    out = tmp_path / "peers.json"
    rc = peers.main(["--cases", "symbolic:mlp", "--modes", "same", "fast", "--steps", "2048",
                     "--rounds", "2", "--rllte-venv", str(tmp_path / "no-venv"), "--json", str(out)])
    assert rc == 0
    res = json.loads(out.read_text())
    pairs = {(p["mode"], p["what"]): p for p in res["pairs"]}
    assert set(pairs) == {("same", "PPO"), ("same", "PPO + RND"), ("fast", "PPO"), ("fast", "PPO + RND")}
    for mode in ("same", "fast"):
        rnd = pairs[(mode, "PPO + RND")]
        assert rnd["ratio"] == pytest.approx(rnd["explab"]["steps_per_s"] / rnd["peer"]["steps_per_s"])
        assert rnd["peer"]["envs"] == ("Gymnasium" if mode == "same" else "envpool")
        assert pairs[(mode, "PPO")]["peer"] is None  # no SB3 here
    assert pairs[("fast", "PPO")]["explab"]["envs"] == "envpool"
    assert pairs[("same", "PPO")]["explab"]["threads"] == 1
    for row in res["limits"]:
        assert 0 < row["env_us"] and 0 < row["net_us"]
        assert row["bound_steps_per_s"] == pytest.approx(1e6 / (row["env_us"] + row["net_us"]))
        # How near the bound explab comes is the benchmark's figure, not a test's: it moves
        # with whatever else the machine runs. The test checks it is the figure it claims.
        assert row["explab_fraction"] == pytest.approx(row["explab_steps_per_s"] / row["bound_steps_per_s"])
        assert row["explab_fraction"] > 0


def test_peers_rejects_a_bad_case(peers, capsys):
    with pytest.raises(SystemExit):
        peers.parse_args(["--cases", "symbolic:pixel_cnn"])
    assert "pixel_cnn needs pixels" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        peers.parse_args(["--cases", "voxels:mlp"])


# The classic-control cases at a tiny budget: short segments and few gradient steps (the same
# on both sides, since SB3 is configured from explab's config).
TINY_CLASSIC = ["ppo.num_steps=32", "ppo.epochs=2", "dqn.num_steps=16", "dqn.gradient_steps=8",
                "dqn.learning_starts=64"]


def test_peers_classic_cases_race_sb3_in_both_modes_and_split_the_time(peers, tmp_path, monkeypatch):
    # One torch thread on every side, so that the fast mode's path runs without
    # oversubscribing a small shared machine.
    monkeypatch.setattr(peers, "DEFAULT_THREADS", 1)
    have_sb3 = peers.sb3_available()
    out = tmp_path / "classic.json"
    rc = peers.main(["--cases", "mountaincar:gauss", "cartpole:dqn", "--modes", "same", "fast",
                     "--steps", "256", "--rounds", "2", "--fast-threads", "1",
                     "--classic-set", *TINY_CLASSIC,
                     "--rllte-venv", str(tmp_path / "no-venv"), "--json", str(out)])
    assert rc == 0
    res = json.loads(out.read_text())
    assert res["limits"] == []  # no bound for classic control
    assert res["meta"]["classic_steps"] == 256 and res["meta"]["classic_set"] == TINY_CLASSIC
    pairs = {(p["mode"], p["classic"]): p for p in res["pairs"]}
    assert set(pairs) == {(m, c) for m in ("same", "fast") for c in ("mountaincar:gauss", "cartpole:dqn")}
    for (mode, key), p in pairs.items():
        s = p["settings"]
        if key == "mountaincar:gauss":
            assert p["what"] == "Gaussian PPO" and p["peer_name"] == "Stable-Baselines3 PPO"
            assert s["env"] == "gym:MountainCarContinuous-v0" and s["hidden"] == [64, 64]
            assert s["ppo"]["num_steps"] == 32 and s["ppo"]["epochs"] == 2 and s["ppo"]["num_minibatches"] == 8
            steps_per_update = 8 * 32
        else:
            assert p["what"] == "DQN" and p["peer_name"] == "Stable-Baselines3 DQN"
            assert s["env"] == "gym:CartPole-v1" and s["hidden"] == [256, 256]
            assert s["dqn"]["gradient_steps"] == 8 and s["dqn"]["double"] is False
            steps_per_update = 4 * 16
        e = p["explab"]
        assert e["envs"] == "Gymnasium" and e["threads"] == 1
        assert e["steps"] == max(2, -(-256 // steps_per_update)) * steps_per_update
        assert len(e["rounds_steps_per_s"]) == 2 and e["median_steps_per_s"] > 0
        for r in (e, p["peer"]) if have_sb3 else (e,):
            f = r["profile"]
            assert min(f["env_us"], f["act_us"], f["learn_us"]) > 0
            assert f["total_us"] == pytest.approx(f["env_us"] + f["act_us"] + f["collect_other_us"] + f["learn_us"])
            # The split's phases lie within the timed rounds: their total cannot exceed the
            # rounds' time per step (how much of it they cover depends on the machine's load).
            assert f["total_us"] <= 1e6 * r["seconds"] / r["steps"] * (1 + 1e-9)
        if have_sb3:
            q = p["peer"]
            assert q["steps"] == e["steps"] and q["envs"] == "Gymnasium" and q["threads"] == 1
            assert p["ratio"] == pytest.approx(e["steps_per_s"] / q["steps_per_s"])
            assert p["ratio_median"] == pytest.approx(e["median_steps_per_s"] / q["median_steps_per_s"])
        else:
            assert p["peer"] is None and p["ratio"] is None


def test_peers_classic_cases_are_selectable_and_in_the_defaults(peers, capsys):
    args = peers.parse_args(["--cases", "cartpole:dqn", "symbolic:mlp", "--steps", "100"])
    assert args.cases == [("cartpole", "dqn"), ("symbolic", "mlp")] and args.classic_steps == 100
    assert {"mountaincar:gauss", "cartpole:dqn"} <= {f"{o}:{e}" for o, e in peers.parse_args([]).cases}
    with pytest.raises(SystemExit):
        peers.parse_args(["--cases", "cartpole:ppo"])
    assert "cartpole:dqn" in capsys.readouterr().err


def test_peers_classic_sb3_gets_the_same_network_and_settings(peers):
    pytest.importorskip("stable_baselines3")
    import classic_peers as cp
    import torch
    from stable_baselines3.common.vec_env import VecNormalize

    from explab.config import build_config

    for key in cp.CLASSIC_CASES:
        case = cp.CASES[key]
        cfg = build_config(overrides=cp.classic_overrides(case, 1, 0))
        mine = cp.ClassicExplabContender(cfg, "explab")
        try:
            if case.algo == "ppo":
                peer = cp.SB3GaussianPPOContender(cfg, 1, peers._sb3_extractor_class())
                sb3, ours = peer.model.policy, mine.trainer.policy
                # The same shared trunk and heads; explab's idle V_int head aside.
                shapes = sorted(tuple(p.shape) for n, p in ours.named_parameters() if not n.startswith("critic_int"))
                assert sorted(tuple(p.shape) for p in sb3.parameters()) == shapes
                assert sb3.share_features_extractor == (not cfg.model.separate_critic)
                assert type(sb3.features_extractor.encoder).__name__ == "FlatEncoder"
                assert float(sb3.log_std.detach()[0]) == cfg.model.log_std_init
                m, ppo, n = peer.model, cfg.ppo, cfg.env.num_envs
                assert (m.n_steps, m.n_epochs, m.batch_size) == (ppo.num_steps, ppo.epochs, n * ppo.num_steps // ppo.num_minibatches)
                assert (m.gamma, m.gae_lambda, m.ent_coef, m.vf_coef, m.max_grad_norm) == (
                    ppo.gamma, ppo.gae_lambda, ppo.ent_coef, ppo.vf_coef, ppo.max_grad_norm)
                want = torch.optim.RMSprop if ppo.optimizer == "rmsprop" else torch.optim.Adam
                assert type(sb3.optimizer) is want
                # normalize_reward: SB3 scales its rewards the same way, clipped at 10
                assert isinstance(m.get_env(), VecNormalize) == cfg.normalize_reward
            elif case.algo == "ddpg":
                peer = cp.SB3DDPGContender(cfg, 1)
                m, ddpg, learner = peer.model, cfg.ddpg, mine.trainer.learner
                for sb3_net, ours in ((m.actor, learner.actor), (m.critic, learner.critic)):
                    assert sorted(tuple(p.shape) for p in sb3_net.parameters()) == sorted(
                        tuple(p.shape) for p in ours.parameters())
                assert (m.train_freq.frequency, m.gradient_steps, m.batch_size, m.tau, m.gamma) == (
                    ddpg.num_steps, cfg.env.num_envs * ddpg.num_steps, ddpg.batch_size, ddpg.tau, ddpg.gamma)
                assert (m.buffer_size, m.learning_starts) == (ddpg.buffer_size, ddpg.learning_starts)
                assert type(m.actor.optimizer) is torch.optim.RMSprop
                noise = m.action_noise
                assert float(noise._sigma[0]) == ddpg.noise_sigma and noise._theta == ddpg.noise_theta
            else:
                peer = cp.SB3DQNContender(cfg, 1)
                q = peer.model.q_net
                assert sorted(tuple(p.shape) for p in q.parameters()) == sorted(
                    tuple(p.shape) for p in mine.trainer.learner.q.parameters())
                m, dqn = peer.model, cfg.dqn
                assert (m.train_freq.frequency * cfg.env.num_envs, m.gradient_steps, m.batch_size) == (
                    dqn.num_steps * cfg.env.num_envs, dqn.gradient_steps, dqn.batch_size)
                assert (m.buffer_size, m.learning_starts, m.target_update_interval) == (
                    dqn.buffer_size, dqn.learning_starts, dqn.target_update_every)
                # The same epsilon at the same step of the nominal run.
                for steps in (0, 8_000, 16_000, 50_000):
                    m.num_timesteps = mine.trainer.learner.env_steps = steps
                    assert m.exploration_schedule(1.0) == pytest.approx(mine.trainer.learner.epsilon)
            peer.close()
        finally:
            mine.close()
