"""Rollout episode masks, and that the intrinsic bonus really reaches the PPO update."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from explab.agents.base import two_stream_advantages
from explab.config import build_config
from explab.core.advantage import gae
from explab.envs.minigrid import make_minigrid
from explab.training import Trainer
from explab.training.metrics import read_csv


def _trainer(overrides, *extra, run_dir=None) -> Trainer:
    return Trainer(build_config(overrides=overrides(*extra)), run_dir=run_dir)


# ------------------------------------------------------------------------------ rollout masks
def test_rollout_episode_masks_final_obs_and_bootstrap(overrides):
    tr = _trainer(overrides)  # Empty-5x5, 4 envs x 32 steps, episodes cut at 10 steps
    try:
        tr.collect()
        buf = tr.buffer
        T, N = buf.num_steps, buf.num_envs
        dones = buf.dones
        assert torch.equal(buf.episode_starts[0], torch.ones(N))
        for t in range(T):
            assert torch.equal(buf.episode_starts[t + 1], dones[t]), t

        trunc_only = (buf.truncated > 0) & (buf.terminated == 0)
        assert trunc_only.sum() >= N  # every env is truncated at least once in 32 steps
        assert set(buf.final_obs) == {(int(t), int(i)) for t, i in torch.nonzero(dones)}

        # Truncated steps bootstrap from V(final obs), which is not zero.
        assert (buf.final_values_ext[trunc_only] != 0).all()
        for t, i in torch.nonzero(trunc_only).tolist():
            with torch.no_grad():
                v, _ = tr.policy.values(buf.final_obs[(t, i)][None], torch.zeros(1), None)
            assert buf.final_values_ext[t, i].item() == pytest.approx(v.item(), abs=1e-6)

        # next_obs: the stored final obs at episode ends, obs[t+1] elsewhere.
        nxt = buf.next_obs()
        differs = 0
        for t in range(T):
            for i in range(N):
                if dones[t, i]:
                    assert torch.equal(nxt[t, i], buf.final_obs[(t, i)])
                    differs += int(not torch.equal(nxt[t, i], buf.obs[t + 1, i]))
                else:
                    assert torch.equal(nxt[t, i], buf.obs[t + 1, i])
        assert differs > 0
        trans = buf.transitions()
        assert torch.equal(trans.next_obs, nxt) and torch.equal(trans.dones, dones)
        perm = torch.randperm(T * N)  # gathered successors, in any order, match too
        assert torch.equal(trans.gather_next(perm), nxt.reshape(T * N, *nxt.shape[2:])[perm])
        assert torch.equal(trans.obs, buf.obs[:-1]) and torch.equal(
            trans.episode_starts, buf.episode_starts[:-1]
        )
    finally:
        tr.close()


def test_rollout_matches_a_replayed_reference_env(overrides):
    """Replay each env's actions in a fresh MiniGrid: every stored obs, reward, flag and final
    obs must be what the environment really produced."""
    tr = _trainer(overrides)
    try:
        tr.collect()
        buf = tr.buffer
        for i in range(buf.num_envs):
            ref = make_minigrid("MiniGrid-Empty-5x5-v0", max_episode_steps=10)
            obs, _ = ref.reset()
            assert np.array_equal(buf.obs[0, i].numpy(), obs)
            for t in range(buf.num_steps):
                obs, r, term, trunc, _ = ref.step(int(buf.actions[t, i]))
                assert buf.rewards[t, i].item() == pytest.approx(r)
                assert bool(buf.terminated[t, i]) == term and bool(buf.truncated[t, i]) == trunc
                if term or trunc:
                    assert np.array_equal(buf.final_obs[(t, i)].numpy(), obs)
                    obs, _ = ref.reset()
                assert np.array_equal(buf.obs[t + 1, i].numpy(), obs), (t, i)
    finally:
        tr.close()


# ----------------------------------------------------------------------- the bonus shapes PPO
def test_int_coef_changes_advantages_on_the_same_buffer(overrides):
    tr = _trainer(overrides, "intrinsic.method=rnd", "intrinsic.int_coef=0.5")
    try:
        tr.warmup()
        tr.collect()
        buf = tr.buffer
        raw = tr.intrinsic.compute(buf.transitions())
        assert (raw > 0).all()
        buf.int_rewards = tr.int_norm(raw)
        with torch.no_grad():
            last_ext, last_int = tr.policy.values(tr.obs, tr.starts, tr.state)

        adv = {}
        for coef in (0.0, 0.5, 1.0):
            tr.cfg.intrinsic.int_coef = coef
            two_stream_advantages(tr.learner, buf, last_ext.clone(), last_int.clone(), tr.learner.gae_lambda)
            adv[coef] = buf.advantages.clone()
        assert not torch.allclose(adv[0.0], adv[0.5])

        cfg, ic = tr.cfg.ppo, tr.cfg.intrinsic
        a_ext, _ = gae(
            buf.rewards,
            buf.values_ext,
            last_ext,
            buf.terminated,
            buf.truncated,
            buf.final_values_ext,
            cfg.gamma,
            cfg.gae_lambda,
        )
        torch.testing.assert_close(adv[0.0], ic.ext_coef * a_ext)
        a_int = adv[1.0] - adv[0.0]
        torch.testing.assert_close(adv[0.5] - adv[0.0], 0.5 * a_int, rtol=1e-4, atol=1e-5)
        torch.testing.assert_close(buf.returns_int, a_int + buf.values_int, rtol=1e-4, atol=1e-5)

        # The intrinsic stream is non-episodic: its GAE runs straight through episode ends.
        assert buf.dones.sum() > 0
        gi, lam = ic.gamma, cfg.gae_lambda
        nxt_adv = torch.zeros(buf.num_envs)
        for t in reversed(range(buf.num_steps)):
            next_v = last_int if t == buf.num_steps - 1 else buf.values_int[t + 1]
            delta = buf.int_rewards[t] + gi * next_v - buf.values_int[t]
            nxt_adv = delta + gi * lam * nxt_adv
            torch.testing.assert_close(a_int[t], nxt_adv, rtol=1e-4, atol=1e-5)
    finally:
        tr.close()


def test_intrinsic_episodic_cuts_the_intrinsic_return_at_episode_ends(overrides):
    """``intrinsic.episodic=true`` overrides RND's non-episodic stream: the intrinsic GAE then
    restarts at every done, as Episodic Curiosity's does."""
    tr = _trainer(overrides, "intrinsic.method=rnd", "intrinsic.episodic=true")
    try:
        assert tr.learner.int_episodic and not type(tr.intrinsic).episodic
        tr.warmup()
        tr.collect()
        buf = tr.buffer
        buf.int_rewards = tr.int_norm(tr.intrinsic.compute(buf.transitions()))
        with torch.no_grad():
            last_ext, last_int = tr.policy.values(tr.obs, tr.starts, tr.state)
        two_stream_advantages(tr.learner, buf, last_ext, last_int, tr.learner.gae_lambda)
        assert buf.dones.sum() > 0
        gi, lam = tr.cfg.intrinsic.gamma, tr.cfg.ppo.gae_lambda
        returns = buf.returns_int
        nxt_adv = torch.zeros(buf.num_envs)
        for t in reversed(range(buf.num_steps)):
            next_v = last_int if t == buf.num_steps - 1 else buf.values_int[t + 1]
            live = 1.0 - buf.dones[t].float()
            delta = buf.int_rewards[t] + gi * next_v * live - buf.values_int[t]
            nxt_adv = delta + gi * lam * live * nxt_adv
            torch.testing.assert_close(returns[t] - buf.values_int[t], nxt_adv, rtol=1e-4, atol=1e-5)
    finally:
        tr.close()
    tr = _trainer(overrides, "intrinsic.method=rnd")
    try:
        assert not tr.learner.int_episodic  # RND's own choice when the key is unset
    finally:
        tr.close()


def test_learn_with_int_coef_changes_the_update(tmp_path, overrides):
    trainers = {}
    try:
        bufs, params = {}, {}
        for coef in (0.0, 0.5):
            # One after the other: each Trainer seeds the global RNGs it then draws from.
            tr = trainers[coef] = _trainer(
                overrides,
                "intrinsic.method=rnd",
                f"intrinsic.int_coef={coef}",
                run_dir=tmp_path / f"coef_{coef}",
            )
            tr.warmup()
            tr.collect()
            bufs[coef] = (tr.buffer.obs.clone(), tr.buffer.actions.clone())
            metrics = tr.learn(None)
            assert metrics["rnd/loss"] > 0 and metrics["intrinsic/raw_mean"] > 0
            params[coef] = {k: v.clone() for k, v in tr.policy.state_dict().items()}
        # Same seed, same data: only the coefficient differs.
        assert torch.equal(bufs[0.0][0], bufs[0.5][0]) and torch.equal(bufs[0.0][1], bufs[0.5][1])
        b0, b5 = trainers[0.0].buffer, trainers[0.5].buffer
        torch.testing.assert_close(b0.int_rewards, b5.int_rewards)
        torch.testing.assert_close(b0.returns_ext, b5.returns_ext)
        assert not torch.allclose(b0.advantages, b5.advantages)
        assert any(not torch.equal(params[0.0][k], params[0.5][k]) for k in params[0.0])
    finally:
        for tr in trainers.values():
            tr.close()


def _rnd_losses(overrides, *extra) -> list[float]:
    cfg = build_config(
        overrides=overrides(
            "env.id=minigrid:MiniGrid-Empty-8x8-v0",
            "env.max_episode_steps=none",
            "ppo.num_steps=64",
            "total_steps=2560",  # 10 updates of 4 envs x 64 steps
            "intrinsic.method=rnd",
            "intrinsic.int_coef=0.5",
            "intrinsic.rnd.hidden=[256,256]",
            "intrinsic.rnd.embed_dim=128",
            "intrinsic.rnd.epochs=4",
            *extra,
        )
    )
    with Trainer(cfg) as tr:
        tr.train()
        rows = read_csv(tr.run_dir / "metrics.csv")
    assert len(rows) == 10
    return [r["rnd/loss"] for r in rows]


def test_rnd_predictor_loss_falls_during_training(overrides):
    """Against a control arm whose predictor does not learn (lr 0): the normaliser drifts the
    same way in both, so only the trained arm's extra fall is the predictor's learning."""
    loss = _rnd_losses(overrides)
    control = _rnd_losses(overrides, "intrinsic.rnd.lr=0", "name=control")
    first, last = np.mean(loss[:2]), np.mean(loss[-2:])
    assert last < 0.7 * first, loss
    assert last < 0.7 * np.mean(control[-2:]), (loss, control)


def test_a_bonus_spike_moves_the_advantages_as_gae_predicts(tmp_path, overrides):
    """One spike in the bonus, passed through learn(): the advantages before it in the same
    env move by int_coef * spike * (gamma * lambda)^(t0 - t), and nowhere else. A bonus added
    after the advantages were computed (rllte 1.0.1's bug) would move nothing."""
    from explab.intrinsic.base import Bonus

    T0, E0, SPIKE, COEF = 20, 1, 3.0, 0.5
    advantages = {}
    for spike in (0.0, SPIKE):
        tr = _trainer(overrides, "intrinsic.method=rnd", f"intrinsic.int_coef={COEF}",
                      "intrinsic.normalize=false", run_dir=tmp_path / f"spike_{spike}")
        try:
            tr.collect()
            bonus = torch.zeros(tr.buffer.num_steps, tr.num_envs)
            bonus[T0, E0] = spike
            tr.intrinsic.score = lambda batch, b=bonus: (Bonus(b.clone()), {})
            tr.learn(None)
            advantages[spike] = tr.buffer.advantages.clone()
        finally:
            tr.close()
    diff = advantages[SPIKE] - advantages[0.0]
    gl = tr.cfg.intrinsic.gamma * tr.cfg.ppo.gae_lambda
    expected = torch.zeros_like(diff)
    for t in range(T0 + 1):
        expected[t, E0] = COEF * SPIKE * gl ** (T0 - t)
    torch.testing.assert_close(diff, expected, rtol=1e-4, atol=1e-5)
