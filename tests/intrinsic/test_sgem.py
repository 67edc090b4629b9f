"""SGEM: predictions are causal and aligned (x̂_k from o_{1:k-δ} and a_{k-δ..k-1}), the
bonus is masked for the first δ-1 transitions of every episode, the KL is the closed form,
the loss falls, the bonuses do not depend on where rollouts are cut, and a checkpoint round
trip is exact."""

from __future__ import annotations

import io

import gymnasium as gym
import numpy as np
import pytest
import torch

from explab.config import build_config
from explab.core.rollout import Transitions
from explab.errors import ConfigError
from explab.intrinsic import METHODS
from explab.intrinsic.sgem import LEGACY, SGEM, SGEMConfig, kl_standard_normal
from explab.training import Trainer

VEC = gym.spaces.Box(-np.inf, np.inf, (5,), np.float32)
PIX = gym.spaces.Box(0, 255, (42, 42, 1), np.uint8)
DISC = gym.spaces.Discrete(4)
BOX = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)

SMALL = {"lstm_hidden": 32, "z_dim": 8, "target_dim": 16, "feature_dim": 32,
         "encoder_hidden": [32], "target_hidden": [32], "action_embed": 8, "decoder_hidden": [32]}


def _sgem(obs_space=VEC, action_space=DISC, num_envs=3, seed=0, **kw) -> SGEM:
    torch.manual_seed(seed)
    return SGEM(obs_space, action_space, num_envs, SGEMConfig(**{**SMALL, **kw}),
                pixels=obs_space is PIX)


class Timeline:
    """A fake run of ``N`` envs for ``steps`` steps: ``obs[t]`` is where ``actions[t]`` was
    taken; an episode ends at ``(t, env)`` in ``ends``, whose successor is then ``final[t]``
    while ``obs[t + 1]`` opens the next episode."""

    def __init__(self, steps, N, ends, obs_space=VEC, action_space=DISC, seed=0):
        g = torch.Generator().manual_seed(seed)
        shape = tuple(obs_space.shape)
        if obs_space.dtype == np.uint8:
            self.obs = torch.randint(0, 256, (steps + 1, N, *shape), generator=g, dtype=torch.uint8)
            self.final = torch.randint(0, 256, (steps, N, *shape), generator=g, dtype=torch.uint8)
        else:
            self.obs = torch.randn(steps + 1, N, *shape, generator=g)
            self.final = torch.randn(steps, N, *shape, generator=g)
        if isinstance(action_space, gym.spaces.Discrete):
            self.actions = torch.randint(0, int(action_space.n), (steps, N), generator=g)
        else:  # unclipped, as a Gaussian policy samples them
            self.actions = 2 * torch.randn(steps, N, *action_space.shape, generator=g)
        self.dones = torch.zeros(steps, N)
        for t, n in ends:
            self.dones[t, n] = 1
        self.starts = torch.cat([torch.ones(1, N), self.dones])
        self.N = N

    def rollout(self, a: int, b: int) -> Transitions:
        finals = {(t - a, n): self.final[t, n] for t in range(a, b) for n in range(self.N)
                  if self.dones[t, n]}
        return Transitions(obs=self.obs[a:b], actions=self.actions[a:b],
                           episode_starts=self.starts[a:b], dones=self.dones[a:b],
                           successors=self.obs[a + 1:b + 1], finals=finals)

    def episode_index(self) -> torch.Tensor:
        """Each transition's index within its episode, counted by hand."""
        j = torch.zeros_like(self.dones, dtype=torch.long)
        for n in range(self.N):
            count = 0
            for t in range(len(self.dones)):
                count = 0 if self.starts[t, n] else count + 1
                j[t, n] = count
        return j


def _params(m: torch.nn.Module) -> list[torch.Tensor]:
    return [p.detach().clone() for p in m.parameters()]


def _same(a: list[torch.Tensor], m: torch.nn.Module) -> bool:
    return all(torch.equal(x, y) for x, y in zip(a, m.parameters(), strict=True))


def _differs(a: torch.Tensor, b: torch.Tensor) -> bool:
    return float((a - b).abs().max()) > 1e-4


# -- causality and alignment -----------------------------------------------------------------


@pytest.mark.parametrize("delta", [1, 3, 5])
@pytest.mark.parametrize("action_space", [DISC, BOX], ids=["discrete", "box"])
def test_prediction_is_causal_and_aligned(delta, action_space):
    """Transition t predicts x_k, k = t + 2 (1-based: obs[t] is o_{t+1}), from o_{1:k-δ} =
    obs[0 .. t+1-δ] and a_{k-δ..k-1} = actions[t+1-δ .. t], and from nothing else."""
    T, t = 12, 9
    sgem = _sgem(action_space=action_space, num_envs=2, delta=delta)
    tl = Timeline(T, 2, [], action_space=action_space, seed=1)
    base = tl.rollout(0, T)
    x_hat, x, valid = sgem.predict(base)
    assert valid[t].all()

    def with_obs(i):
        obs = base.obs.clone()
        obs[i] += 3.0
        return Transitions(obs=obs, actions=base.actions, episode_starts=base.episode_starts,
                           dones=base.dones, successors=torch.cat([obs[1:], tl.obs[T:]]))

    def with_action(i):
        acts = base.actions.clone()
        acts[i] = (acts[i] + 1) % action_space.n if action_space is DISC else acts[i].neg() * 0.3 + 0.5
        return Transitions(obs=base.obs, actions=acts, episode_starts=base.episode_starts,
                           dones=base.dones, successors=base.successors)

    first = t + 1 - delta  # o_{k-δ}
    for i in range(first + 1, T):  # later observations (o_k itself at i = t + 1 included)
        torch.testing.assert_close(sgem.predict(with_obs(i))[0][t], x_hat[t], rtol=0, atol=1e-6)
    for i in (first, 0):
        assert _differs(sgem.predict(with_obs(i))[0][t], x_hat[t]), i
    for i in range(first, t + 1):
        assert _differs(sgem.predict(with_action(i))[0][t], x_hat[t]), i
    for i in (first - 1, t + 1):
        torch.testing.assert_close(sgem.predict(with_action(i))[0][t], x_hat[t], rtol=0, atol=1e-6)
    # The target is f* of the successor, o_k = obs[t + 1].
    torch.testing.assert_close(x[t], sgem.target(base.obs[t + 1]))
    # The bonus is eta * E_q[1/2 ||g(z) - x||^2] over bonus_samples draws (the generator's
    # next ones, which compute leaves unspent) ...
    sgem.cfg.eta = 3.0
    state = sgem.gen.get_state()
    bonus = sgem.compute(base)
    assert torch.equal(sgem.gen.get_state(), state)
    h_o, seq_act, valid_, _ = sgem._belief(base)
    idx = torch.nonzero(valid_.flatten()).flatten()
    mu, sigma = sgem._latent(h_o, seq_act, idx)
    eps = torch.randn((sgem.cfg.bonus_samples, *mu.shape), generator=torch.Generator().manual_seed(0)
                      .set_state(state))
    err = 0.5 * (sgem.net.decoder(mu + sigma * eps) - x.flatten(0, 1)[idx]).pow(2).sum(-1).mean(0)
    want = torch.zeros(T * 2)
    want[idx] = 3.0 * err
    torch.testing.assert_close(bonus.values, want.view(T, 2).detach())
    # ... and with bonus=mean (Eq. 1 read literally) eta / 2 * ||x_hat - x||^2 at the mean.
    sgem.cfg.bonus = "mean"
    bonus = sgem.compute(base)
    torch.testing.assert_close(bonus.values[t], 1.5 * (x_hat[t] - x[t]).pow(2).sum(-1))


def test_nothing_crosses_an_episode_start_even_across_rollouts():
    """The belief restarts with the episode: changing the previous episode's observations or
    actions (in the previous rollout too) leaves every valid prediction of the new one alone."""
    delta, N = 3, 2
    ends = [(5, 0), (9, 1)]  # env 1's episode ends at the last step of the first rollout
    tl = Timeline(20, N, ends, seed=2)

    def predictions(tl_):
        sgem = _sgem(num_envs=N, delta=delta, lr=0.0)
        sgem.score(tl_.rollout(0, 10))
        return sgem.predict(tl_.rollout(10, 20))

    x_hat, _, valid = predictions(tl)
    other = Timeline(20, N, ends, seed=2)
    other.obs[:6, 0] += 5.0
    other.actions[:6, 0] = (other.actions[:6, 0] + 1) % 4
    other.obs[:10, 1] -= 5.0
    other.actions[:10, 1] = (other.actions[:10, 1] + 2) % 4
    x_hat2, _, valid2 = predictions(other)
    assert torch.equal(valid, valid2) and valid[:, 0].all() and not valid[:2, 1].any()
    m = valid.bool()
    torch.testing.assert_close(x_hat2[m], x_hat[m], rtol=0, atol=1e-6)


# -- the mask --------------------------------------------------------------------------------


@pytest.mark.parametrize("delta", [1, 2, 4])
def test_bonus_is_masked_for_the_first_delta_minus_one_transitions_of_each_episode(delta):
    N = 4
    # env 0: a start mid-rollout; env 1: an episode that starts late in rollout 1 and goes on
    # in rollout 2; env 2: a start at the first step of rollout 2, another inside it;
    # env 3: episodes of 1 and 2 steps.
    ends = [(4, 0), (8, 1), (9, 2), (12, 2), (2, 3), (3, 3), (5, 3)]
    tl = Timeline(20, N, ends, seed=3)
    expected = (tl.episode_index() >= delta - 1).float()
    sgem = _sgem(num_envs=N, delta=delta)
    for a, b in ((0, 10), (10, 20)):
        bonus, _ = sgem.score(tl.rollout(a, b))
        assert torch.equal(bonus.valid, expected[a:b]), (a, b)
        assert (bonus.values[bonus.valid == 0] == 0).all()
        assert (bonus.values[bonus.valid == 1] > 0).all()
    if delta == 1:
        assert expected.all()


def test_a_rollout_without_a_valid_transition_trains_nothing_but_moves_the_state_on():
    sgem = _sgem(delta=6, num_envs=2)
    tl = Timeline(8, 2, [], seed=4)
    before = _params(sgem.net)
    bonus, metrics = sgem.score(tl.rollout(0, 3))
    assert not bonus.valid.any() and metrics == {} and _same(before, sgem.net)
    bonus, _ = sgem.score(tl.rollout(3, 8))
    assert torch.equal(bonus.valid[:, 0], torch.tensor([0.0, 0, 1, 1, 1]))


# -- the loss --------------------------------------------------------------------------------


def test_kl_is_the_closed_form_and_torchs():
    g = torch.Generator().manual_seed(5)
    mu = torch.randn(7, 6, generator=g)
    sigma = torch.rand(7, 6, generator=g) * 2 + 0.05
    closed = 0.5 * (sigma**2 + mu**2 - 1 - torch.log(sigma**2)).sum(-1)
    ref = torch.distributions.kl_divergence(
        torch.distributions.Normal(mu, sigma), torch.distributions.Normal(0.0, 1.0)).sum(-1)
    torch.testing.assert_close(kl_standard_normal(mu, sigma), closed)
    torch.testing.assert_close(kl_standard_normal(mu, sigma), ref)
    assert float(kl_standard_normal(torch.zeros(3), torch.ones(3))) == 0.0


def test_update_loss_is_reconstruction_plus_beta_kl():
    sgem = _sgem(delta=2, beta=0.37)
    metrics = sgem.update(Timeline(10, 3, [(4, 1)], seed=6).rollout(0, 10))
    assert metrics["sgem/loss"] == pytest.approx(metrics["sgem/recon"] + 0.37 * metrics["sgem/kl"], rel=1e-5)
    assert metrics["sgem/kl"] > 0


@pytest.mark.parametrize("settings", [{}, LEGACY], ids=["default", "legacy"])
@pytest.mark.parametrize("obs_space", [VEC, PIX], ids=["vector", "pixels"])
def test_loss_falls_on_a_fixed_batch_and_not_with_lr_zero(obs_space, settings):
    tl = Timeline(12, 3, [(7, 2)], obs_space=obs_space, seed=7)
    if obs_space is PIX:  # 7 x 7 blocks: iid pixel noise would give f* nearly one embedding
        g = torch.Generator().manual_seed(0)
        tl.obs, tl.final = (torch.randint(0, 256, (n, 3, 6, 6, 1), generator=g, dtype=torch.uint8)
                            .repeat_interleave(7, 2).repeat_interleave(7, 3) for n in (13, 12))
    batch = tl.rollout(0, 12)  # every env starts an episode at t=0: the kept state is moot
    trained = _sgem(obs_space, delta=3, lr=3e-3, **settings)
    control = _sgem(obs_space, delta=3, lr=0.0, **settings)
    for m in (trained, control):  # the whitening's statistics: then fixed, as the batch is
        m.warmup(batch.next_obs.flatten(0, 1))
    start = trained.compute(batch).values.sum()
    assert torch.equal(start, control.compute(batch).values.sum())
    first = trained.update(batch)["sgem/loss"]
    before = _params(control.net)
    for _ in range(60):
        last = trained.update(batch)["sgem/loss"]
        control.update(batch)
    assert last < 0.6 * first
    assert trained.compute(batch).values.sum() < 0.6 * start
    assert _same(before, control.net)
    if settings:  # the mean's bonus is deterministic
        assert torch.equal(control.compute(batch).values.sum(), start)
    else:  # the expected one draws anew each time, about the same
        assert control.compute(batch).values.sum() > 0.85 * start


def test_score_is_compute_then_update():
    tl = Timeline(16, 3, [(3, 0), (9, 2)], seed=8)
    a, b = _sgem(delta=4, seed=3), _sgem(delta=4, seed=3)
    for lo, hi in ((0, 8), (8, 16)):
        got, m_a = a.score(tl.rollout(lo, hi))
        want = b.compute(tl.rollout(lo, hi))
        m_b = b.update(tl.rollout(lo, hi))
        # torch's LSTM takes another kernel without autograd: equal up to rounding
        torch.testing.assert_close(got.values, want.values, rtol=1e-6, atol=1e-6)
        assert torch.equal(got.valid, want.valid) and m_a == m_b
        assert all(torch.equal(p, q) for p, q in zip(a.net.parameters(), b.net.parameters(), strict=True))


def test_epochs_step_more_but_move_the_state_on_once_and_the_clip_holds():
    tl = Timeline(10, 3, [(4, 1)], seed=12)
    one, two = _sgem(delta=3, seed=5, epochs=1), _sgem(delta=3, seed=5, epochs=2, max_grad_norm=0.01)
    one.update(tl.rollout(0, 10))
    two.update(tl.rollout(0, 10))
    for a, b in zip(one.env_state, two.env_state, strict=True):
        assert torch.equal(a, b)
    assert not _same(_params(one.net), two.net)
    norm = torch.linalg.vector_norm(torch.stack([p.grad.norm() for p in two.net.parameters()]))
    assert float(norm) <= 0.01 * (1 + 1e-4)


# -- rollout boundaries ----------------------------------------------------------------------

CUT_CASES = {
    "vector-discrete-d4": (VEC, DISC, 4),
    "vector-discrete-d1": (VEC, DISC, 1),
    "pixels-box-d3": (PIX, BOX, 3),
}


@pytest.mark.parametrize("case", sorted(CUT_CASES))
@pytest.mark.parametrize("cuts", [(20,), (2, 18, 13, 7)], ids=["halves", "uneven"])
def test_bonuses_do_not_depend_on_where_rollouts_are_cut(case, cuts):
    """With the model fixed (lr=0), one 40-step rollout gives the bonuses of shorter ones,
    episode ends inside and near the cuts included (also a piece shorter than δ - 1). The
    deterministic bonus and target (``bonus=mean``, ``target_input=raw``): the expected
    bonus's draws and the whitening's statistics follow the rollouts by design."""
    obs_space, action_space, delta = CUT_CASES[case]
    N = 3
    ends = [(5, 0), (18, 0), (19, 1), (21, 1), (30, 1), (10, 2), (20, 2), (22, 2), (23, 2)]
    tl = Timeline(40, N, ends, obs_space=obs_space, action_space=action_space, seed=9)
    fixed = {"bonus": "mean", "target_input": "raw"}
    whole = _sgem(obs_space, action_space, N, seed=4, delta=delta, lr=0.0, **fixed)
    params = _params(whole.net)
    ref, _ = whole.score(tl.rollout(0, 40))
    assert _same(params, whole.net)
    pieces = _sgem(obs_space, action_space, N, seed=4, delta=delta, lr=0.0, **fixed)
    values, valid, lo = [], [], 0
    for size in cuts if sum(cuts) == 40 else (*cuts, 40 - sum(cuts)):
        got, _ = pieces.score(tl.rollout(lo, lo + size))
        values.append(got.values)
        valid.append(got.valid)
        lo += size
    assert lo == 40
    assert torch.equal(torch.cat(valid), ref.valid)
    assert torch.equal(ref.valid, (tl.episode_index() >= delta - 1).float())
    torch.testing.assert_close(torch.cat(values), ref.values, rtol=1e-5, atol=1e-6)


# -- checkpoints -----------------------------------------------------------------------------


def test_state_dict_round_trip_gives_identical_bonuses():
    tl = Timeline(30, 3, [(8, 0), (12, 1), (17, 2)], seed=10)
    a = _sgem(delta=4, seed=0)
    a.score(tl.rollout(0, 10))
    b = _sgem(delta=4, seed=1)  # other weights, other noise, no kept context
    blob = io.BytesIO()
    torch.save(a.state_dict(), blob)
    blob.seek(0)
    b.load_state_dict(torch.load(blob, weights_only=False))
    for lo, hi in ((10, 20), (20, 30)):
        got_a, m_a = a.score(tl.rollout(lo, hi))
        got_b, m_b = b.score(tl.rollout(lo, hi))
        assert torch.equal(got_a.values, got_b.values) and torch.equal(got_a.valid, got_b.valid)
        assert m_a == m_b
    assert all(torch.equal(p, q) for p, q in zip(a.net.parameters(), b.net.parameters(), strict=True))
    # Without the kept context the bonuses of the next rollout would differ.
    c = _sgem(delta=4, seed=0)
    c.score(tl.rollout(0, 10))
    fresh = _sgem(delta=4, seed=0)
    fresh.load_state_dict({**c.state_dict(), "env_state": fresh.state_dict()["env_state"]})
    assert not torch.equal(c.compute(tl.rollout(10, 20)).valid, fresh.compute(tl.rollout(10, 20)).valid)


# -- spaces ----------------------------------------------------------------------------------


@pytest.mark.parametrize("obs_space", [VEC, PIX], ids=["vector", "pixels"])
@pytest.mark.parametrize("action_space", [DISC, gym.spaces.Discrete(3, start=2), BOX],
                         ids=["discrete", "discrete-start", "box"])
def test_observation_and_action_spaces(obs_space, action_space):
    sgem = _sgem(obs_space, action_space, delta=3)
    tl = Timeline(10, 3, [(4, 0)], obs_space=obs_space, action_space=action_space, seed=11)
    if isinstance(action_space, gym.spaces.Discrete):
        tl.actions += action_space.start
    batch = tl.rollout(0, 10)
    bonus = sgem.compute(batch)
    assert bonus.values.shape == bonus.valid.shape == (10, 3)
    assert torch.isfinite(bonus.values).all() and bonus.valid.sum() > 0
    metrics = sgem.update(batch)
    assert all(np.isfinite(v) for v in metrics.values())
    if action_space is BOX:  # the window sees the clipped action
        clipped = Transitions(obs=batch.obs, actions=batch.actions.clamp(-1, 1),
                              episode_starts=batch.episode_starts, dones=batch.dones,
                              successors=batch.successors, finals=batch.finals)
        assert (batch.actions.abs() > 1).any()
        torch.testing.assert_close(sgem.compute(clipped).values, sgem.compute(batch).values)


def test_registered_with_its_attributes():
    assert METHODS["sgem"] is SGEM
    assert not SGEM.episodic and SGEM.config_class is SGEMConfig
    # RND's whitening needs a warm-up; the first version's raw f* none
    assert _sgem().needs_warmup and not _sgem(**LEGACY).needs_warmup
    with pytest.raises(TypeError, match="Discrete and Box"):
        SGEM(VEC, gym.spaces.MultiDiscrete([2, 2]), 2, SGEMConfig(**SMALL))


# -- config and the trainer ------------------------------------------------------------------


@pytest.mark.parametrize(("override", "key"), [
    ("delta=0", "delta"), ("delta=-2", "delta"), ("eta=-1.0", "eta"), ("beta=-0.5", "beta"),
    ("lr=-0.001", "lr"), ("epochs=0", "epochs"), ("lstm_hidden=0", "lstm_hidden"),
    ("z_dim=0", "z_dim"), ("target_dim=0", "target_dim"), ("max_grad_norm=0", "max_grad_norm"),
    ("decoder_hidden=[0]", "decoder_hidden"),
])
def test_bad_settings_are_one_clear_error(override, key):
    with pytest.raises(ConfigError) as info:
        build_config(overrides=["intrinsic.method=sgem", f"intrinsic.sgem.{override}"])
    assert f"intrinsic.sgem.{key}" in str(info.value)
    name, value = override.split("=")
    with pytest.raises(ConfigError, match=f"intrinsic.sgem.{name}"):
        SGEM(VEC, DISC, 2, SGEMConfig(**{**SMALL, name: eval(value)}))


def test_defaults_validate_and_delta_one_is_allowed():
    cfg = build_config(overrides=["intrinsic.method=sgem"])
    assert cfg.intrinsic.sgem.delta == 6
    build_config(overrides=["intrinsic.method=sgem", "intrinsic.sgem.delta=1",
                            "intrinsic.sgem.max_grad_norm=null", "intrinsic.sgem.eta=0"])


SMALL_OVERRIDES = tuple(f"intrinsic.sgem.{k}={v}".replace(" ", "") for k, v in SMALL.items())


@pytest.mark.parametrize("extra", [
    ("algo=a2c", "a2c.num_steps=16", "model.core=lstm"),
    ("env.id=gym:MountainCarContinuous-v0", "env.max_episode_steps=50"),
], ids=["minigrid-a2c-lstm", "gym-box-ppo"])
def test_trains_through_the_trainer(extra, overrides):
    cfg = build_config(overrides=overrides(*extra, "intrinsic.method=sgem", "intrinsic.sgem.delta=3",
                                           *SMALL_OVERRIDES, "total_steps=256"))
    with Trainer(cfg) as tr:
        tr.train()
        rows = (tr.run_dir / "metrics.csv").read_text()
    header = rows.splitlines()[0]
    assert "sgem/loss" in header and "intrinsic/raw_mean" in header


# -- embed=policy: the policy's encoder, gradient stopped -------------------------------------


def test_embed_policy_reads_the_policy_encoder_and_never_trains_it():
    from explab.nets import build_encoder

    torch.manual_seed(0)
    encoder = build_encoder("universe", (42, 42, 1), [], pixels=True)
    m = _sgem(PIX, num_envs=2, embed="policy")
    m.share_encoder(encoder)
    assert m.net.obs_embed is None and m.policy_encoder is encoder
    assert m.net.lstm_o.lstm.input_size == encoder.out_dim
    before = _params(encoder)
    tl = Timeline(24, 2, [(9, 0)], obs_space=PIX)
    losses = [m.update(tl.rollout(0, 24))["sgem/loss"] for _ in range(3)]
    assert _same(before, encoder), "SGEM's update moved the policy's encoder"
    assert all(p.grad is None for p in encoder.parameters())
    assert losses[-1] < losses[0]
    # the bonus follows the policy's features: another encoder gives other bonuses
    m.env_state = m.initial_state()
    b1 = m.compute(tl.rollout(0, 24)).values
    with torch.no_grad():
        for p in encoder.parameters():
            p.mul_(1.5)
    b2 = m.compute(tl.rollout(0, 24)).values
    assert _differs(b1, b2)


def test_embed_policy_without_a_policy_encoder_is_one_clear_error():
    m = _sgem(embed="policy")
    with pytest.raises(ConfigError, match="intrinsic.sgem.embed=own"):
        m.share_encoder(None)
    with pytest.raises(ConfigError, match="intrinsic.sgem.embed"):
        build_config(overrides=["intrinsic.method=sgem", "intrinsic.sgem.embed=shared"])
    own = _sgem()
    own.share_encoder(None)  # embed=own ignores the offer
    assert own.net.obs_embed is not None and own.policy_encoder is None


def test_embed_policy_through_the_trainer_shares_the_live_encoder_and_resumes(overrides, tmp_path):
    args = overrides("algo=a2c", "a2c.num_steps=16", "model.core=lstm", "intrinsic.method=sgem",
                     "intrinsic.sgem.delta=3", "intrinsic.sgem.embed=policy", *SMALL_OVERRIDES,
                     f"run_root={tmp_path}", "name=shared", "checkpoint_every_steps=128")
    with Trainer(build_config(overrides=[*args, "total_steps=128"])) as tr:
        assert tr.intrinsic.policy_encoder is tr.policy.encoder
        tr.train()
        state = tr.intrinsic.state_dict()
    with Trainer(build_config(overrides=[*args, "total_steps=256"]), resume=True) as tr:
        assert tr.global_step == 128 and tr.intrinsic.policy_encoder is tr.policy.encoder
        for k, v in tr.intrinsic.state_dict()["net"].items():
            assert torch.equal(v, state["net"][k]), k
        tr.train()
        header = (tr.run_dir / "metrics.csv").read_text().splitlines()[0]
    assert "sgem/kl" in header
