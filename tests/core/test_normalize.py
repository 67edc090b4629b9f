"""Running statistics and the per-environment discounted-return reward normaliser."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from helpers import assert_resume_matches, state_of

from explab.core.normalize import DiscountedReturnNormalizer, RunningMeanStd

EPS_COUNT = 1e-4  # RunningMeanStd's default prior: count 1e-4 of mean 0, var 1


def _with_prior(data: np.ndarray, eps: float = EPS_COUNT) -> tuple[np.ndarray, np.ndarray]:
    """Mean and variance of ``data`` (axis 0) merged with the prior pseudo-sample (mean 0,
    var 1, weight eps): mean = sum x / (n + eps), E[x^2] = (eps * 1 + sum x^2) / (n + eps)."""
    n = data.shape[0]
    mean = data.sum(0) / (n + eps)
    second = (eps * 1.0 + (data**2).sum(0)) / (n + eps)
    return mean, second - mean**2


def test_running_mean_std_matches_numpy_over_batches():
    rng = np.random.default_rng(0)
    batches = [
        rng.normal(loc=[3.0, -2.0, 0.5], scale=[1.0, 4.0, 0.1], size=(n, 3)) for n in (7, 1, 30, 12)
    ]
    rms = RunningMeanStd((3,))
    for b in batches:
        rms.update(torch.from_numpy(b))
    data = np.concatenate(batches)
    mean, var = _with_prior(data)
    np.testing.assert_allclose(rms.mean.numpy(), mean, rtol=0, atol=1e-9)
    np.testing.assert_allclose(rms.var.numpy(), var, rtol=0, atol=1e-9)
    assert rms.count == pytest.approx(len(data) + EPS_COUNT)
    # And, given how small the prior is, plain numpy statistics within 1e-3 relative.
    np.testing.assert_allclose(rms.mean.numpy(), data.mean(0), rtol=1e-3)
    np.testing.assert_allclose(rms.var.numpy(), data.var(0), rtol=1e-3)


def test_running_mean_std_tiny_prior_matches_numpy_within_1e6():
    rng = np.random.default_rng(1)
    batches = [rng.uniform(-5, 5, size=(n, 2)) for n in (4, 9, 2, 25)]
    rms = RunningMeanStd((2,), epsilon=1e-12)
    for b in batches:
        rms.update(torch.from_numpy(b).float())
    data = np.concatenate(batches).astype(np.float32).astype(np.float64)
    np.testing.assert_allclose(rms.mean.numpy(), data.mean(0), rtol=0, atol=1e-6)
    np.testing.assert_allclose(rms.var.numpy(), data.var(0), rtol=0, atol=1e-6)


def test_running_mean_std_normalize_and_state_roundtrip():
    rms = RunningMeanStd(())
    rms.update(torch.tensor([1.0, 2.0, 3.0, 4.0]))
    x = torch.tensor([10.0, -10.0, 2.5])
    out = rms.normalize(x, clip=2.0)
    expected = ((x.double() - rms.mean) / torch.sqrt(rms.var + 1e-8)).clamp(-2, 2).float()
    torch.testing.assert_close(out, expected)
    assert out.max().item() == pytest.approx(2.0) and out.min().item() == pytest.approx(-2.0)
    other = RunningMeanStd(())
    other.load_state_dict(rms.state_dict())
    other.update(torch.tensor([5.0]))
    rms.update(torch.tensor([5.0]))
    assert torch.equal(other.mean, rms.mean) and torch.equal(other.var, rms.var)


def _per_env_returns(rewards: np.ndarray, gamma: float, start: np.ndarray) -> np.ndarray:
    """R_t = gamma * R_{t-1} + r_t down each environment's column, never reset."""
    out = np.zeros_like(rewards)
    running = start.copy()
    for t in range(rewards.shape[0]):
        running = gamma * running + rewards[t]
        out[t] = running
    return out


def _mixed_returns(rewards: np.ndarray, gamma: float) -> np.ndarray:
    """The CleanRL issue 360 bug: iterating over ``rewards.T`` (the env axis) with a running
    return of shape [T], which accumulates across environments instead of through time."""
    out = np.zeros_like(rewards.T)
    running = np.zeros(rewards.shape[0])
    for i, r in enumerate(rewards.T):
        running = gamma * running + r
        out[i] = running
    return out.T


@pytest.mark.parametrize("gamma", [0.99, 0.5])
def test_discounted_return_normalizer_per_env_through_time(gamma):
    T, N = 4, 3
    # Env 0 gets a steady bonus, env 1 a burst, env 2 nothing: mixing the env axis into the
    # recursion would spread env 0's return into the others.
    r1 = np.array([[1.0, 0.0, 0.0], [1.0, 5.0, 0.0], [1.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    r2 = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 0.0], [1.0, 0.0, 2.0], [1.0, 0.0, 0.0]])
    assert r1.shape == r2.shape == (T, N)

    norm = DiscountedReturnNormalizer(N, gamma)
    out1 = norm(torch.from_numpy(r1).float())
    out2 = norm(torch.from_numpy(r2).float())
    assert out1.dtype == torch.float32 and out1.shape == (T, N)

    ret1 = _per_env_returns(r1, gamma, np.zeros(N))
    ret2 = _per_env_returns(r2, gamma, ret1[-1])  # carried across calls, not reset
    # e.g. env 0 at the end of call 1: 1 + g + g^2 + g^3
    assert ret1[-1, 0] == pytest.approx(1 + gamma + gamma**2 + gamma**3)
    np.testing.assert_allclose(norm.returns.numpy(), ret2[-1], rtol=0, atol=1e-6)

    _, var1 = _with_prior(ret1.reshape(-1))
    _, var2 = _with_prior(np.concatenate([ret1.reshape(-1), ret2.reshape(-1)]))
    exp1 = r1 / np.sqrt(var1 + 1e-8)
    exp2 = r2 / np.sqrt(var2 + 1e-8)
    np.testing.assert_allclose(out1.numpy(), exp1, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(out2.numpy(), exp2, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(norm.rms.var.numpy(), var2, rtol=1e-9)

    # The wrong-axis recursion would give a clearly different scale.
    m1 = _mixed_returns(r1, gamma)
    _, var_mixed = _with_prior(m1.reshape(-1))
    wrong1 = r1 / np.sqrt(var_mixed + 1e-8)
    assert not np.allclose(wrong1, exp1, rtol=1e-3)
    assert not np.allclose(out1.numpy(), wrong1, rtol=1e-3)


def test_discounted_return_normalizer_envs_are_independent():
    # Adding reward to env 0 only must not change the running return of env 1.
    a = DiscountedReturnNormalizer(2, 0.9)
    b = DiscountedReturnNormalizer(2, 0.9)
    base = torch.tensor([[0.0, 1.0], [0.0, 1.0], [0.0, 1.0]])
    a(base)
    b(base + torch.tensor([[3.0, 0.0], [0.0, 0.0], [2.0, 0.0]]))
    assert a.returns[1].item() == pytest.approx(b.returns[1].item())
    assert a.returns[1].item() == pytest.approx(1 + 0.9 + 0.81)
    assert b.returns[0].item() == pytest.approx(3 * 0.81 + 2)


def test_discounted_return_normalizer_state_roundtrip():
    rng = np.random.default_rng(3)
    a = DiscountedReturnNormalizer(3, 0.99)
    a(torch.from_numpy(rng.random((5, 3))).float())
    b = DiscountedReturnNormalizer(3, 0.99)
    b.load_state_dict(a.state_dict())
    nxt = torch.from_numpy(rng.random((5, 3))).float()
    assert torch.equal(a(nxt), b(nxt))


def test_episodic_returns_restart_after_each_done_and_scaled_rewards_are_clipped():
    """``dones``: the discounted return of an extrinsic reward restarts after an episode's last
    step, per env (SB3's VecNormalize); the statistics are those of those returns."""
    gamma = 0.9
    rng = np.random.default_rng(0)
    rewards = rng.normal(size=(40, 3))
    dones = rng.random((40, 3)) < 0.2
    expect = np.zeros_like(rewards)
    running = np.zeros(3)
    for t in range(40):
        running = running * gamma + rewards[t]
        expect[t] = running
        running = running * (1 - dones[t])
    norm = DiscountedReturnNormalizer(3, gamma)
    out = norm(torch.tensor(rewards, dtype=torch.float32), dones=torch.tensor(dones, dtype=torch.float32))
    ref = RunningMeanStd(())
    ref.update(torch.tensor(expect.reshape(-1), dtype=torch.float64))
    torch.testing.assert_close(norm.rms.var, ref.var)
    torch.testing.assert_close(out, (torch.tensor(rewards) / torch.sqrt(ref.var + 1e-8)).float())
    # without dones the returns run on through the episode ends: other statistics
    other = DiscountedReturnNormalizer(3, gamma)
    other(torch.tensor(rewards, dtype=torch.float32))
    assert not torch.allclose(other.rms.var, norm.rms.var)
    # while the statistics have seen little, one large reward is held at the clip
    for clip, top in ((None, 7.28), (5.0, 5.0)):
        fresh = DiscountedReturnNormalizer(1, 0.99)
        small = fresh(torch.zeros(50, 1), clip=clip)
        big = fresh(torch.tensor([[0.0], [25.0]]), clip=clip)
        assert float(small.abs().max()) == 0.0 and float(big.max()) == pytest.approx(top, abs=0.01)


def test_normalize_reward_trains_on_scaled_rewards_and_resumes_exactly(tmp_path):
    from explab.config import build_config
    from explab.errors import ConfigError
    from explab.training import Trainer

    def cfg(root, *extra):
        return build_config(None, None, [
            "env.id=gym:Pendulum-v1", "env.num_envs=2", "ppo.num_steps=32", "ppo.num_minibatches=2",
            "normalize_reward=true", "total_steps=256", "eval.episodes=0", "progress=false",
            "tensorboard=false", f"run_root={root}", *extra])

    def state(tr: Trainer) -> tuple[dict[str, torch.Tensor], torch.Tensor, float]:
        return state_of(tr), tr.ext_norm.rms.var.clone(), float(tr.buffer.rewards.abs().max())

    (_, _, biggest), _ = assert_resume_matches(cfg(tmp_path), tmp_path, 128, state=state)
    # Pendulum's rewards lie in [-16.3, 0]; scaled by a return std of tens, they shrink
    assert biggest < 5.0
    with pytest.raises(ConfigError, match="normalize_reward"):
        build_config(None, None, ["env.id=gym:CartPole-v1", "algo=dqn", "normalize_reward=true"])


def test_an_unnormalised_bonus_is_scaled_like_the_normalised_reward(tmp_path):
    """normalize_reward with intrinsic.normalize=false: the bonus adds to the reward as if the
    env paid it, divided by the same return std, so eta keeps its weight against the reward."""
    from explab.config import build_config
    from explab.training import Trainer

    cfg = build_config(None, None, [
        "env.id=gym:Pendulum-v1", "env.num_envs=2", "ppo.num_steps=32", "ppo.num_minibatches=2",
        "normalize_reward=true", "intrinsic.method=icm", "intrinsic.normalize=false",
        "intrinsic.icm.encoder=identity", "intrinsic.icm.beta=1", "intrinsic.icm.eta=6",
        "total_steps=64", "eval.episodes=0", "progress=false", "tensorboard=false", f"run_root={tmp_path}"])
    with Trainer(cfg) as tr:
        seen = {}
        real = tr.intrinsic.score

        def score(batch):
            bonus, m = real(batch)
            seen["raw"] = bonus.values.clone()
            return bonus, m

        tr.intrinsic.score = score
        tr.train()
        scale = torch.sqrt(tr.ext_norm.rms.var + 1e-8)
        torch.testing.assert_close(tr.buffer.int_rewards, (seen["raw"] / scale).float())
        assert float(scale) > 2.0  # Pendulum's returns: the bonus really is scaled down
