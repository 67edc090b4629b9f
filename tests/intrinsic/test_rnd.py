"""RND: the bonus of an often-seen observation falls well below that of a novel one."""

from __future__ import annotations

import io

import gymnasium as gym
import numpy as np
import torch

from explab.core.rollout import Transitions
from explab.envs.minigrid import make_minigrid
from explab.intrinsic.rnd import RND, RNDConfig

SHAPE = (7, 7, 3)


def _varied_obs(n: int, seed: int) -> torch.Tensor:
    """Real symbolic observations from random play on random layouts."""
    env = make_minigrid("MiniGrid-DoorKey-8x8-v0", layout_seed=None, max_episode_steps=20)
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    out = []
    for _ in range(n):
        out.append(obs)
        obs, _, term, trunc, _ = env.step(int(rng.integers(0, 7)))
        if term or trunc:
            obs, _ = env.reset()
    return torch.from_numpy(np.stack(out))


def _random_grid(n: int, seed: int) -> torch.Tensor:
    """Grid observations with random object, colour and state codes in every cell."""
    g = torch.Generator().manual_seed(seed)
    obj = torch.randint(0, 11, (n, 7, 7, 1), generator=g)
    col = torch.randint(0, 6, (n, 7, 7, 1), generator=g)
    st = torch.randint(0, 3, (n, 7, 7, 1), generator=g)
    return torch.cat([obj, col, st], dim=-1).to(torch.uint8)


def _batch(obs: torch.Tensor, T: int, N: int) -> Transitions:
    rep = obs.expand(T, N, *obs.shape).clone()
    zeros = torch.zeros(T, N)
    return Transitions.from_next_obs(
        obs=rep,
        actions=torch.zeros(T, N, dtype=torch.long),
        next_obs=rep,
        episode_starts=zeros,
        dones=zeros,
    )


def _rnd() -> RND:
    torch.manual_seed(0)
    cfg = RNDConfig(
        lr=1e-3, hidden=[64, 64], embed_dim=32, update_proportion=1.0, epochs=1, num_minibatches=2
    )
    return RND(gym.spaces.Box(0, 255, SHAPE, np.uint8), gym.spaces.Discrete(7), 4, cfg)


def _rnd_lr0() -> RND:
    rnd = _rnd()
    for group in rnd.optimizer.param_groups:
        group["lr"] = 0.0
    return rnd


def test_rnd_bonus_falls_on_repeated_observation():
    """The predictor's learning, not the observation normaliser's drift (update() merges the
    batch into it), makes the bonus fall: a control arm with the predictor's learning rate at
    0 sees the same batches, so the same normaliser, and is the baseline. (Without it the
    test was confounded: the drift alone cuts the fixed observation's bonus 30-fold.)"""
    control = _rnd_lr0()
    control.warmup(_varied_obs(400, seed=0))
    rnd = _rnd()
    rnd.warmup(_varied_obs(400, seed=0))
    fixed = _varied_obs(1, seed=1)[0]
    novel = _random_grid(16, seed=2)
    assert not any(torch.equal(fixed, x) for x in novel)

    before_fixed = rnd.bonus(fixed[None]).item()
    batch = _batch(fixed, T=8, N=4)
    losses = [rnd.update(batch)["rnd/loss"] for _ in range(60)]
    for _ in range(60):
        control.update(batch)
    torch.testing.assert_close(control.obs_rms.mean, rnd.obs_rms.mean)
    control_fixed = control.bonus(fixed[None]).item()
    after_fixed = rnd.bonus(fixed[None]).item()
    assert after_fixed < 0.2 * control_fixed
    after_novel = rnd.bonus(novel).mean().item()

    assert losses[-1] < 0.1 * losses[0]
    assert after_fixed < 0.2 * before_fixed
    assert after_fixed < 0.2 * after_novel
    # Every novel observation stays far more surprising than the trained one.
    assert (rnd.bonus(novel) > 2 * after_fixed).all()


def test_rnd_compute_does_not_train_and_process_scores_before_updating():
    rnd = _rnd()
    rnd.warmup(_varied_obs(100, seed=3))
    obs = _varied_obs(8, seed=4).view(2, 4, *SHAPE)
    batch = Transitions.from_next_obs(
        obs=obs,
        actions=torch.zeros(2, 4, dtype=torch.long),
        next_obs=obs,
        episode_starts=torch.zeros(2, 4),
        dones=torch.zeros(2, 4),
    )
    params = [p.clone() for p in rnd.predictor.parameters()]
    first = rnd.compute(batch)
    assert first.shape == (2, 4) and (first > 0).all()
    assert all(torch.equal(a, b) for a, b in zip(params, rnd.predictor.parameters()))
    torch.testing.assert_close(rnd.compute(batch), first)
    bonus, metrics = rnd.process(batch)
    torch.testing.assert_close(bonus, first)  # scored by the model before this update
    assert "rnd/loss" in metrics
    assert not all(torch.equal(a, b) for a, b in zip(params, rnd.predictor.parameters()))
    target = dict(rnd.target.state_dict())
    rnd.update(batch)
    assert all(
        torch.equal(v, rnd.target.state_dict()[k]) for k, v in target.items()
    )  # target fixed


def test_rnd_bonus_is_per_next_obs():
    rnd = _rnd()
    rnd.warmup(_varied_obs(100, seed=5))
    obs = _varied_obs(6, seed=6).view(3, 2, *SHAPE)
    nxt = torch.flip(obs, dims=[0])
    batch = Transitions.from_next_obs(
        obs=obs,
        actions=torch.zeros(3, 2, dtype=torch.long),
        next_obs=nxt,
        episode_starts=torch.zeros(3, 2),
        dones=torch.zeros(3, 2),
    )
    torch.testing.assert_close(rnd.compute(batch), rnd.bonus(nxt.reshape(6, *SHAPE)).view(3, 2))


def test_rnd_state_roundtrip():
    a = _rnd()
    a.warmup(_varied_obs(50, seed=7))
    batch = _batch(_varied_obs(1, seed=8)[0], T=4, N=2)
    a.update(batch)
    b = _rnd()
    # Through bytes, as a checkpoint does (so no optimizer-state tensors are shared).
    blob = io.BytesIO()
    torch.save(a.state_dict(), blob)
    blob.seek(0)
    b.load_state_dict(torch.load(blob, weights_only=False))
    assert a.update(batch) == b.update(batch)
    probe = _random_grid(4, seed=9)
    torch.testing.assert_close(a.bonus(probe), b.bonus(probe), rtol=0, atol=0)


def test_rnd_update_keeping_no_sample_trains_nothing_and_does_not_crash():
    torch.manual_seed(0)
    cfg = RNDConfig(hidden=[16], embed_dim=8, update_proportion=1e-9, epochs=2, num_minibatches=4)
    rnd = RND(gym.spaces.Box(0, 255, SHAPE, np.uint8), gym.spaces.Discrete(7), 4, cfg)
    before = {k: v.clone() for k, v in rnd.predictor.state_dict().items()}
    metrics = rnd.update(_batch(_varied_obs(1, seed=1)[0], T=2, N=2))
    assert "rnd/loss" not in metrics
    assert all(torch.equal(before[k], v) for k, v in rnd.predictor.state_dict().items())


def test_rnd_update_normalising_once_matches_normalising_every_minibatch(monkeypatch):
    """The batch is normalised once per update when it fits (a speed-up); a batch too big
    for that copy goes minibatch by minibatch. Both must train the predictor to the same
    bits, with several epochs, minibatches and a kept fraction below one."""
    import explab.intrinsic.rnd as rnd_mod

    obs = _varied_obs(48, seed=3)
    trained = []
    for limit in (rnd_mod.NORMED_BYTES, 0):
        monkeypatch.setattr(rnd_mod, "NORMED_BYTES", limit)
        torch.manual_seed(0)
        cfg = RNDConfig(lr=1e-3, hidden=[64, 64], embed_dim=32, update_proportion=0.75,
                        epochs=3, num_minibatches=2)
        rnd = RND(gym.spaces.Box(0, 255, SHAPE, np.uint8), gym.spaces.Discrete(7), 4, cfg)
        batch = Transitions.from_next_obs(
            obs=obs.view(12, 4, *SHAPE), actions=torch.zeros(12, 4, dtype=torch.long),
            next_obs=obs.view(12, 4, *SHAPE), episode_starts=torch.zeros(12, 4),
            dones=torch.zeros(12, 4),
        )
        out = rnd.update(batch)
        trained.append((out["rnd/loss"], [p.detach().clone() for p in rnd.predictor.parameters()]))
    (loss_a, params_a), (loss_b, params_b) = trained
    assert loss_a == loss_b
    assert all(torch.equal(a, b) for a, b in zip(params_a, params_b))
    # the update did train: the predictor moved from its initialisation
    torch.manual_seed(0)
    fresh = RND(gym.spaces.Box(0, 255, SHAPE, np.uint8), gym.spaces.Discrete(7), 4, cfg)
    assert not all(torch.equal(a, b) for a, b in zip(params_a, fresh.predictor.parameters()))
