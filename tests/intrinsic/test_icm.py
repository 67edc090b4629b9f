"""ICM: the bonus is the forward model's feature-space error, the inverse model learns the
action, the losses are weighted by beta, and a checkpoint round trip is exact."""

from __future__ import annotations

import io

import gymnasium as gym
import numpy as np
import pytest
import torch
import torch.nn.functional as F

from explab.core.rollout import Transitions
from explab.intrinsic import icm as icm_module
from explab.intrinsic.icm import ICM, ICMConfig, PixelEncoder, VectorEncoder

VEC = gym.spaces.Box(-np.inf, np.inf, (6,), np.float32)
DISC = gym.spaces.Discrete(4)
BOX = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)


def _cfg(**kw) -> ICMConfig:
    base = {
        "feature_dim": 32,
        "encoder_hidden": [64],
        "hidden": [64],
        "epochs": 1,
        "num_minibatches": 2,
    }
    base.update(kw)
    return ICMConfig(**base)


def _icm(obs_space=VEC, action_space=DISC, seed=0, pixels=False, **kw) -> ICM:
    torch.manual_seed(seed)
    return ICM(obs_space, action_space, 4, _cfg(**kw), pixels=pixels)


def _random_batch(obs_space, action_space, T, N, seed, spread=1.0) -> Transitions:
    g = torch.Generator().manual_seed(seed)
    shape = tuple(obs_space.shape)
    if obs_space.dtype == np.uint8:
        obs = torch.randint(0, 256, (T, N, *shape), generator=g, dtype=torch.uint8)
        nxt = torch.randint(0, 256, (T, N, *shape), generator=g, dtype=torch.uint8)
    else:
        obs = torch.randn(T, N, *shape, generator=g)
        nxt = torch.randn(T, N, *shape, generator=g)
    if isinstance(action_space, gym.spaces.Discrete):
        actions = torch.randint(0, int(action_space.n), (T, N), generator=g) + int(
            action_space.start
        )
    else:  # unclipped, as a Gaussian policy samples them: many lie outside the bounds
        actions = spread * torch.randn(T, N, *action_space.shape, generator=g)
    zeros = torch.zeros(T, N)
    return Transitions.from_next_obs(obs, nxt, actions=actions, episode_starts=zeros, dones=zeros)


def _by_hand(icm: ICM, obs, nxt, actions, space) -> torch.Tensor:
    """eta / 2 * ||phi_hat(s') - phi(s')||^2 straight from the modules."""
    net = icm.net
    with torch.no_grad():
        phi, phi_next = net.encoder(obs), net.encoder(nxt)
        if isinstance(space, gym.spaces.Discrete):
            a = F.one_hot(actions.long() - space.start, space.n).float()
        else:
            low, high = torch.as_tensor(space.low), torch.as_tensor(space.high)
            a = torch.max(torch.min(actions.float(), high), low)
        phi_hat = net.forward_model(torch.cat([phi, a], 1))
        return icm.cfg.eta / 2 * ((phi_hat - phi_next) ** 2).sum(1)


def _params(module: torch.nn.Module) -> list[torch.Tensor]:
    return [p.detach().clone() for p in module.parameters()]


def _untouched(before: list[torch.Tensor], module: torch.nn.Module) -> bool:
    return all(torch.equal(a, b) for a, b in zip(before, module.parameters(), strict=True))


def _all_changed(before: list[torch.Tensor], module: torch.nn.Module) -> bool:
    return all(not torch.equal(a, b) for a, b in zip(before, module.parameters(), strict=True))


# -- the bonus -------------------------------------------------------------------------------


def test_bonus_is_half_eta_squared_feature_error_discrete():
    space = gym.spaces.Discrete(5, start=2)  # the action's index is a - start
    icm = _icm(action_space=space, eta=3.0)
    batch = _random_batch(VEC, space, T=5, N=3, seed=1)
    expected = _by_hand(
        icm,
        batch.obs.reshape(15, 6),
        batch.next_obs.reshape(15, 6),
        batch.actions.reshape(15),
        space,
    )
    torch.testing.assert_close(icm.compute(batch), expected.view(5, 3))
    # Scaled by eta: the same model at eta=1 gives a third.
    icm.cfg.eta = 1.0
    torch.testing.assert_close(icm.compute(batch), expected.view(5, 3) / 3)


def test_bonus_box_uses_clipped_actions_and_is_chunked():
    icm = _icm(action_space=BOX, eta=2.0)
    T, N = 300, 4  # 1200 transitions: more than one scoring chunk
    assert T * N > icm_module.CHUNK
    batch = _random_batch(VEC, BOX, T=T, N=N, seed=2, spread=3.0)
    flat_a = batch.actions.reshape(-1, 2)
    assert (flat_a.abs() > 1).any()
    expected = _by_hand(icm, batch.obs.reshape(-1, 6), batch.next_obs.reshape(-1, 6), flat_a, BOX)
    got = icm.compute(batch)
    assert got.shape == (T, N)
    torch.testing.assert_close(got, expected.view(T, N))
    # Clipping matters: the unclipped actions give other bonuses.
    with torch.no_grad():
        net = icm.net
        phi = net.encoder(batch.obs.reshape(-1, 6))
        raw = net.forward_model(torch.cat([phi, flat_a], 1))
        unclipped = 1.0 * ((raw - net.encoder(batch.next_obs.reshape(-1, 6))) ** 2).sum(1)
    assert not torch.allclose(got.reshape(-1), unclipped)


def test_bonus_uses_the_true_successor_at_episode_ends():
    """From rollout storage: at an episode end the successor is the final observation."""
    icm = _icm()
    T, N = 4, 2
    g = torch.Generator().manual_seed(3)
    stored = torch.randn(T + 1, N, 6, generator=g)
    final = torch.randn(6, generator=g) * 5
    actions = torch.randint(0, 4, (T, N), generator=g)
    batch = Transitions(
        obs=stored[:-1],
        actions=actions,
        episode_starts=torch.zeros(T, N),
        dones=torch.zeros(T, N),
        successors=stored[1:],
        finals={(1, 0): final},
    )
    nxt = stored[1:].clone()
    nxt[1, 0] = final
    expected = _by_hand(
        icm, stored[:-1].reshape(-1, 6), nxt.reshape(-1, 6), actions.reshape(-1), DISC
    )
    torch.testing.assert_close(icm.compute(batch), expected.view(T, N))
    wrong = _by_hand(
        icm, stored[:-1].reshape(-1, 6), stored[1:].reshape(-1, 6), actions.reshape(-1), DISC
    )
    assert not torch.isclose(expected.view(T, N)[1, 0], wrong.view(T, N)[1, 0])


@pytest.mark.parametrize("kind", ["vector", "grid", "pixels"])
@pytest.mark.parametrize("action_space", [DISC, BOX], ids=["discrete", "box"])
def test_shapes_and_finiteness(kind, action_space):
    if kind == "vector":
        space, pixels = VEC, False
    elif kind == "grid":  # MiniGrid's symbolic view: not pixels, so an MLP on the flat grid
        space, pixels = gym.spaces.Box(0, 255, (7, 7, 3), np.uint8), False
    else:
        space, pixels = gym.spaces.Box(0, 255, (42, 42, 3), np.uint8), True
    icm = _icm(space, action_space, pixels=pixels, num_minibatches=3)
    if pixels:
        assert isinstance(icm.net.encoder, PixelEncoder)
        assert icm.net.feature_dim == 288  # 42 -> 21 -> 11 -> 6 -> 3, times 32 filters
    else:
        assert isinstance(icm.net.encoder, VectorEncoder)
        assert icm.net.feature_dim == 32
    batch = _random_batch(space, action_space, T=6, N=4, seed=4, spread=2.0)
    bonus = icm.compute(batch)
    assert bonus.shape == (6, 4) and bonus.dtype == torch.float32
    assert torch.isfinite(bonus).all() and (bonus > 0).all()
    metrics = icm.update(batch)
    assert set(metrics) == {"icm/inverse_loss", "icm/forward_loss"}
    assert all(isinstance(v, float) and np.isfinite(v) and v > 0 for v in metrics.values())
    assert torch.isfinite(icm.compute(batch)).all()


def test_pixel_encoder_is_pathaks_universe_head_on_scaled_input():
    enc = PixelEncoder((42, 42, 3))
    convs = [m for m in enc.conv if isinstance(m, torch.nn.Conv2d)]
    assert len(convs) == 4
    assert all(
        (c.out_channels, c.kernel_size, c.stride, c.padding) == (32, (3, 3), (2, 2), (1, 1))
        for c in convs
    )
    assert sum(isinstance(m, torch.nn.ELU) for m in enc.conv) == 4
    x = torch.randint(0, 256, (5, 42, 42, 3), dtype=torch.uint8)
    with torch.no_grad():
        by_hand = x.float().permute(0, 3, 1, 2) / 255.0
        for c in convs:
            by_hand = F.elu(c(by_hand))
        torch.testing.assert_close(enc(x), by_hand.flatten(1))
    assert PixelEncoder((84, 84, 1)).out_dim == 32 * 6 * 6


def test_class_attributes_device_and_unsupported_spaces():
    assert (ICM.name, ICM.config_class, ICM.needs_warmup, ICM.episodic) == (
        "icm",
        ICMConfig,
        False,
        False,
    )
    icm = ICM(VEC, DISC, 2, _cfg(), device="cpu")
    assert icm.device == torch.device("cpu")
    assert all(p.device == torch.device("cpu") for p in icm.net.parameters())
    with pytest.raises(TypeError, match="Discrete and Box"):
        ICM(VEC, gym.spaces.MultiDiscrete([2, 3]), 2, _cfg())


def test_compute_does_not_train_and_process_scores_first():
    icm = _icm()
    batch = _random_batch(VEC, DISC, T=4, N=4, seed=5)
    before = _params(icm.net)
    first = icm.compute(batch)
    assert _untouched(before, icm.net)
    bonus, metrics = icm.process(batch)
    torch.testing.assert_close(bonus, first)
    assert not _untouched(before, icm.net)
    assert "icm/forward_loss" in metrics


# -- learning --------------------------------------------------------------------------------

S = 8  # states of the toy chain


def _shift_batch(n: int, seed: int) -> Transitions:
    """One-hot states; the action shifts the state by a + 1, so (s, s') determines a."""
    g = torch.Generator().manual_seed(seed)
    s = torch.randint(0, S, (n, 4), generator=g)
    a = torch.randint(0, 4, (n, 4), generator=g)
    obs = F.one_hot(s, S).float()
    nxt = F.one_hot((s + a + 1) % S, S).float()
    zeros = torch.zeros(n, 4)
    return Transitions.from_next_obs(obs, nxt, actions=a, episode_starts=zeros, dones=zeros)


@pytest.mark.parametrize("lr", [1e-3, 0.0])
def test_inverse_model_learns_the_action_discrete(lr):
    space = gym.spaces.Box(0, 1, (S,), np.float32)
    icm = _icm(space, DISC, lr=lr, num_minibatches=4)
    losses = [icm.update(_shift_batch(64, seed=i))["icm/inverse_loss"] for i in range(60)]
    probe = _shift_batch(64, seed=1000)
    with torch.no_grad():
        net = icm.net
        logits = net.inverse(
            torch.cat(
                [net.encoder(probe.obs.reshape(-1, S)), net.encoder(probe.next_obs.reshape(-1, S))],
                1,
            )
        )
    accuracy = (logits.argmax(1) == probe.actions.reshape(-1)).float().mean().item()
    if lr > 0:
        assert losses[-1] < 0.05 and accuracy > 0.99
    else:  # control: an untrained model stays at chance
        assert losses[-1] > 1.0 and accuracy < 0.5
        assert abs(losses[-1] - losses[0]) < 0.1


def _box_shift_batch(n: int, seed: int) -> Transitions:
    """s' = s + clip(a): the inverse model can recover the clipped action, not the raw one."""
    g = torch.Generator().manual_seed(seed)
    s = torch.randn(n, 4, 2, generator=g)
    a = 1.5 * torch.randn(n, 4, 2, generator=g)
    zeros = torch.zeros(n, 4)
    return Transitions.from_next_obs(
        s, s + a.clamp(-1, 1), actions=a, episode_starts=zeros, dones=zeros
    )


@pytest.mark.parametrize("lr", [1e-3, 0.0])
def test_inverse_model_learns_the_clipped_action_box(lr):
    space = gym.spaces.Box(-np.inf, np.inf, (2,), np.float32)
    icm = _icm(space, BOX, lr=lr, num_minibatches=4)
    losses = [icm.update(_box_shift_batch(64, seed=i))["icm/inverse_loss"] for i in range(80)]
    # The clipped actions' variance is about 0.6 per coordinate: chance-level MSE.
    if lr > 0:
        assert losses[-1] < 0.03
    else:
        assert losses[-1] > 0.3


def _chain_batch(states: list[int], seed: int, n: int = 32) -> Transitions:
    """The toy chain of 16 states, starting only from ``states``."""
    g = torch.Generator().manual_seed(seed)
    s = torch.tensor(states)[torch.randint(0, len(states), (n, 4), generator=g)]
    a = torch.randint(0, 4, (n, 4), generator=g)
    zeros = torch.zeros(n, 4)
    obs, nxt = F.one_hot(s, 16).float(), F.one_hot((s + a + 1) % 16, 16).float()
    return Transitions.from_next_obs(obs, nxt, actions=a, episode_starts=zeros, dones=zeros)


@pytest.mark.parametrize("case", ["chain", "random"])
def test_forward_bonus_falls_on_seen_transitions_and_stays_high_on_unseen(case):
    if case == "chain":  # the default beta; the inverse model can learn the action here
        icm = _icm(gym.spaces.Box(0, 1, (16,), np.float32), DISC, seed=0)
        seen, unseen = (
            _chain_batch(list(range(8)), seed=11),
            _chain_batch(list(range(8, 16)), seed=12),
        )
    else:  # random transitions, forward loss only: the features stay fixed
        icm = _icm(beta=1.0, seed=0)
        seen, unseen = (
            _random_batch(VEC, DISC, T=8, N=4, seed=6),
            _random_batch(VEC, DISC, T=8, N=4, seed=7),
        )
    before_seen = icm.compute(seen).mean()
    before_unseen = icm.compute(unseen).mean()
    for _ in range(250):
        icm.update(seen)
    after_seen = icm.compute(seen).mean()
    after_unseen = icm.compute(unseen)
    assert after_seen < 0.2 * before_seen
    assert after_seen < 0.1 * after_unseen.mean()
    assert after_unseen.mean() > 0.5 * before_unseen
    assert (after_unseen > 2 * after_seen).all()


# -- how the losses are weighted -------------------------------------------------------------


def test_beta_one_leaves_the_inverse_head_and_encoder_unchanged():
    icm = _icm(beta=1.0)
    inv, enc, fwd = (
        _params(icm.net.inverse),
        _params(icm.net.encoder),
        _params(icm.net.forward_model),
    )
    for seed in range(3):
        icm.update(_random_batch(VEC, DISC, T=4, N=4, seed=seed))
    assert _untouched(inv, icm.net.inverse)
    # The default: the forward loss sees detached features, so nothing trains the encoder.
    assert _untouched(enc, icm.net.encoder)
    assert _all_changed(fwd, icm.net.forward_model)


def test_beta_zero_leaves_the_forward_head_unchanged():
    icm = _icm(action_space=BOX, beta=0.0)
    inv, enc, fwd = (
        _params(icm.net.inverse),
        _params(icm.net.encoder),
        _params(icm.net.forward_model),
    )
    for seed in range(3):
        icm.update(_random_batch(VEC, BOX, T=4, N=4, seed=seed))
    assert _untouched(fwd, icm.net.forward_model)
    assert _all_changed(inv, icm.net.inverse)
    assert _all_changed(enc, icm.net.encoder)


def test_forward_trains_encoder_switch_gives_the_reference_gradients():
    """Pathak's code has no stop-gradient: its forward loss trains the encoder too."""
    icm = _icm(beta=1.0, forward_trains_encoder=True)
    enc = _params(icm.net.encoder)
    icm.update(_random_batch(VEC, DISC, T=4, N=4, seed=8))
    assert _all_changed(enc, icm.net.encoder)


def _grads_of_update(icm: ICM, batch: Transitions) -> dict[str, torch.Tensor]:
    """The gradients the update's optimizer step sees (one minibatch, one epoch)."""
    seen: dict[str, torch.Tensor] = {}
    step = icm.optimizer.step

    def record(*args, **kw):
        for name, p in icm.net.named_parameters():
            seen[name] = None if p.grad is None else p.grad.clone()
        return step(*args, **kw)

    icm.optimizer.step = record
    icm.update(batch)
    return seen


@pytest.mark.parametrize("forward_trains_encoder", [False, True])
@pytest.mark.parametrize("action_space", [DISC, BOX], ids=["discrete", "box"])
def test_update_gradient_is_the_beta_weighted_loss(action_space, forward_trains_encoder):
    beta = 0.3
    icm = _icm(
        action_space=action_space,
        beta=beta,
        num_minibatches=1,
        forward_trains_encoder=forward_trains_encoder,
    )
    batch = _random_batch(VEC, action_space, T=4, N=4, seed=9, spread=2.0)
    net = icm.net
    obs, nxt = batch.obs.reshape(16, 6), batch.next_obs.reshape(16, 6)
    # The losses by hand, as specified.
    phi, phi_next = net.encoder(obs), net.encoder(nxt)
    pred = net.inverse(torch.cat([phi, phi_next], 1))
    if action_space is DISC:
        a_enc = F.one_hot(batch.actions.reshape(16), 4).float()
        l_inv = F.cross_entropy(pred, batch.actions.reshape(16))
    else:
        a_enc = batch.actions.reshape(16, 2).clamp(-1, 1)
        l_inv = F.mse_loss(pred, a_enc)
    if not forward_trains_encoder:
        phi, phi_next = phi.detach(), phi_next.detach()
    phi_hat = net.forward_model(torch.cat([phi, a_enc], 1))
    l_fwd = 0.5 * ((phi_hat - phi_next) ** 2).sum(1).mean()
    net.zero_grad()
    ((1 - beta) * l_inv + beta * l_fwd).backward()
    expected = {n: p.grad.clone() for n, p in net.named_parameters()}
    net.zero_grad(set_to_none=True)

    got = _grads_of_update(icm, batch)
    assert set(got) == set(expected)
    for name, want in expected.items():
        torch.testing.assert_close(got[name], want, rtol=1e-4, atol=1e-6, msg=name)


# -- checkpoints -----------------------------------------------------------------------------


@pytest.mark.parametrize("action_space", [DISC, BOX], ids=["discrete", "box"])
def test_state_roundtrip(action_space):
    a = _icm(action_space=action_space, seed=0, num_minibatches=4)
    batch = _random_batch(VEC, action_space, T=8, N=4, seed=10, spread=2.0)
    a.update(batch)
    b = _icm(action_space=action_space, seed=1, num_minibatches=4)  # other weights, other rng
    assert not torch.equal(a.compute(batch), b.compute(batch))
    blob = io.BytesIO()
    torch.save(a.state_dict(), blob)
    blob.seek(0)
    b.load_state_dict(torch.load(blob, weights_only=False))
    torch.testing.assert_close(a.compute(batch), b.compute(batch), rtol=0, atol=0)
    assert a.update(batch) == b.update(batch)
    torch.testing.assert_close(a.compute(batch), b.compute(batch), rtol=0, atol=0)
    assert all(
        torch.equal(p, q) for p, q in zip(a.net.parameters(), b.net.parameters(), strict=True)
    )


@pytest.mark.parametrize("pixels", [False, True])
@pytest.mark.parametrize("forward_trains_encoder", [False, True])
def test_one_batch_score_equals_compute_then_update(pixels: bool, forward_trains_encoder: bool) -> None:
    """The fused path (one pass, each frame encoded once, finals swapped in) gives the bonus
    and the weights that compute() then update() give, and is taken only for one batch."""
    space = gym.spaces.Box(0, 255, (42, 42, 1), np.uint8) if pixels else VEC
    T, N = 5, 3
    g = torch.Generator().manual_seed(3)
    if pixels:
        frames = torch.randint(0, 256, (T + 1, N, 42, 42, 1), generator=g, dtype=torch.uint8)
        final = torch.randint(0, 256, (42, 42, 1), generator=g, dtype=torch.uint8)
    else:
        frames = torch.randn(T + 1, N, 6, generator=g)
        final = torch.randn(6, generator=g)
    actions = torch.randint(0, 4, (T, N), generator=g)
    batch = Transitions(obs=frames[:-1], actions=actions, episode_starts=torch.zeros(T, N),
                        dones=torch.zeros(T, N), successors=frames[1:], finals={(2, 1): final})
    kw = {"pixels": pixels, "num_minibatches": 1, "forward_trains_encoder": forward_trains_encoder}
    if pixels:
        kw.update(feature_dim=288)
    a, b = _icm(space, **kw), _icm(space, **kw)
    before = [p.detach().clone() for p in a.net.parameters()]
    expected = a.compute(batch)
    a.update(batch)
    bonus, metrics = b.score(batch)
    torch.testing.assert_close(bonus.values, expected, rtol=1e-5, atol=1e-6)
    # One Adam step moves a weight by up to lr (1e-3) whatever its gradient's size, so where
    # a gradient is near 0 the two paths' rounding (the fused path convolves another batch)
    # can show as ~2e-6 (seen once in 689 tests): weights agree to 2 % of a step, and the
    # step itself is far larger than that, so a wrong gradient would not pass.
    step = 1e-3
    for pa, pb in zip(a.net.parameters(), b.net.parameters()):
        torch.testing.assert_close(pa, pb, rtol=0, atol=0.02 * step)
    moved_by = max(float((pa - p0).abs().max()) for pa, p0 in zip(a.net.parameters(), before))
    assert moved_by > 0.5 * step
    assert set(metrics) == {"icm/inverse_loss", "icm/forward_loss"}
    # the final observation, not the next episode's first, is the successor at (2, 1)
    moved = Transitions(obs=batch.obs, actions=actions, episode_starts=batch.episode_starts,
                        dones=batch.dones, successors=batch.successors, finals={})
    assert not torch.allclose(_icm(space, **kw).score(moved)[0].values[2, 1], bonus.values[2, 1])


def test_score_with_minibatches_is_compute_then_update_exactly() -> None:
    a, b = _icm(num_minibatches=2), _icm(num_minibatches=2)
    batch = _random_batch(VEC, DISC, 6, 4, seed=1)
    expected = a.compute(batch)
    a.update(batch)
    bonus, _ = b.score(batch)
    assert torch.equal(bonus.values, expected)
    for pa, pb in zip(a.net.parameters(), b.net.parameters()):
        assert torch.equal(pa, pb)


@pytest.mark.parametrize("lr", [1e-3, 0.0])
def test_losses_fall_on_a_fixed_pixel_batch_with_the_vizdoom_settings(lr: float) -> None:
    """Pathak's ViZDoom settings (one fused pass a rollout, the forward loss training the
    encoder) on fixed 42 x 42 frames: both losses fall, and stay put with a zero rate."""
    space = gym.spaces.Box(0, 255, (42, 42, 1), np.uint8)
    g = torch.Generator().manual_seed(0)
    frames = torch.randint(0, 256, (9, 4, 42, 42, 1), generator=g, dtype=torch.uint8)
    batch = Transitions(obs=frames[:-1], actions=torch.randint(0, 4, (8, 4), generator=g),
                        episode_starts=torch.zeros(8, 4), dones=torch.zeros(8, 4), successors=frames[1:])
    icm = _icm(space, pixels=True, feature_dim=288, hidden=[256], num_minibatches=1, lr=lr,
               eta=0.01, forward_trains_encoder=True)
    first = icm.score(batch)[1]
    for _ in range(40):
        last = icm.score(batch)[1]
    for key in ("icm/inverse_loss", "icm/forward_loss"):
        if lr > 0:
            assert last[key] < 0.5 * first[key], key
        else:
            assert last[key] == pytest.approx(first[key]), key


# -- the arm report's continuous ICM: the state as its own features, beta = 1 ---------------------


def _linear_dynamics_batch(seed: int, n: int = 64) -> Transitions:
    """s' = 0.9 s + 0.1 clip(a) on a 3-D state with 2-D actions: learnable from (s, a)."""
    g = torch.Generator().manual_seed(seed)
    s = torch.randn(n, 4, 3, generator=g)
    a = 1.5 * torch.randn(n, 4, 2, generator=g)
    nxt = 0.9 * s + 0.1 * torch.cat([a.clamp(-1, 1), a[..., :1].clamp(-1, 1)], -1)
    zeros = torch.zeros(n, 4)
    return Transitions.from_next_obs(s, nxt, actions=a, episode_starts=zeros, dones=zeros)


@pytest.mark.parametrize("optimizer", ["rmsprop", "adam"])
def test_identity_features_forward_loss_falls_on_a_fixed_batch(optimizer):
    space = gym.spaces.Box(-np.inf, np.inf, (3,), np.float32)
    icm = _icm(space, BOX, lr=3e-3, beta=1.0, eta=2.0, encoder="identity", optimizer=optimizer,
               num_minibatches=1)
    assert isinstance(icm.optimizer, torch.optim.RMSprop if optimizer == "rmsprop" else torch.optim.Adam)
    batch = _linear_dynamics_batch(0)
    # phi is the state itself: the bonus is eta/2 * ||f(s, a) - s'||^2 on raw states
    nxt = batch.next_obs.reshape(-1, 3)
    torch.testing.assert_close(icm.net.encoder(nxt), nxt)
    inverse = _params(icm.net.inverse)
    first = icm.update(batch)["icm/forward_loss"]
    losses = [icm.update(batch)["icm/forward_loss"] for _ in range(150)]
    assert losses[-1] < 0.1 * first
    # beta = 1: no inverse loss trains anything
    assert _untouched(inverse, icm.net.inverse)
    bonus = icm.compute(batch)
    assert bonus.shape == (64, 4) and float(bonus.mean()) < 0.1 * 2.0 * first


def test_identity_features_control_without_learning_stays_high():
    space = gym.spaces.Box(-np.inf, np.inf, (3,), np.float32)
    icm = _icm(space, BOX, lr=0.0, beta=1.0, encoder="identity", num_minibatches=1)
    batch = _linear_dynamics_batch(0)
    first = icm.update(batch)["icm/forward_loss"]
    last = [icm.update(batch)["icm/forward_loss"] for _ in range(20)][-1]
    assert last == pytest.approx(first)


def test_identity_features_with_beta_zero_is_refused():
    from explab.config import build_config
    from explab.errors import ConfigError

    with pytest.raises(ConfigError, match="intrinsic.icm.beta"):
        build_config(None, None, ["env.id=gym:Pendulum-v1", "intrinsic.method=icm",
                                  "intrinsic.icm.encoder=identity", "intrinsic.icm.beta=0"])
    with pytest.raises(ConfigError, match="intrinsic.icm.beta"):
        build_config(None, None, ["env.id=gym:Pendulum-v1", "intrinsic.method=icm", "intrinsic.icm.beta=1.5"])
