"""DDPG: its soft targets, OU noise, warm-up, critic target and action bounds by hand, the
replay of Box actions, an exact resume, and that it learns Pendulum."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from conftest import eval_returns

from explab.agents.ddpg import DDPG
from explab.config import build_config
from explab.core.noise import GaussianNoise, OrnsteinUhlenbeckNoise
from explab.errors import ConfigError
from explab.training import Trainer

OBS = gym.spaces.Box(-5.0, 5.0, (3,), np.float32)
# Asymmetric bounds, so that scaling to the Box is tested, not just [-1, 1].
ACT = gym.spaces.Box(np.array([-2.0, 0.0], np.float32), np.array([-1.0, 5.0], np.float32))


def _cfg(*extra: str):
    return build_config(overrides=[
        "algo=ddpg", "env.id=gym:Pendulum-v1", "env.num_envs=2", "ddpg.hidden=[16,16]",
        "ddpg.learning_starts=0", "ddpg.gradient_steps=1", "ddpg.batch_size=6", "ddpg.gamma=0.9",
        "progress=false", "tensorboard=false", *extra,
    ])


def _learner(*extra: str, use_intrinsic: bool = False, act_space: gym.Space = ACT) -> DDPG:
    torch.manual_seed(0)
    return DDPG(OBS, act_space, _cfg(*extra), pixels=False, use_intrinsic=use_intrinsic)


def _batch() -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(3)
    return {
        "obs": torch.randn(6, 3, generator=g),
        "next_obs": torch.randn(6, 3, generator=g),
        "actions": torch.stack([torch.rand(6, generator=g) - 2.0, 5.0 * torch.rand(6, generator=g)], 1),
        "rewards": torch.tensor([1.0, -2.0, 0.5, 3.0, 0.0, 1.0]),
        "int_rewards": torch.tensor([0.5, 0.0, 2.0, -1.0, 1.0, 0.25]),
        # Rows 1 and 4 terminated; the others (row 2 a truncation, say: its next_obs is the
        # final one and terminated is 0) bootstrap.
        "terminated": torch.tensor([0.0, 1.0, 0.0, 0.0, 1.0, 0.0]),
    }


def _feed(learner: DDPG, monkeypatch, batch: dict[str, torch.Tensor]) -> None:
    """The learner's replay hands out ``batch`` on every draw."""
    monkeypatch.setattr(learner.replay, "add_rollout", lambda buf: None)
    monkeypatch.setattr(learner.replay, "sample", lambda n, rng: {k: v.clone() for k, v in batch.items()})
    learner.replay.size = 10**6


class _Seg:
    """What ``learn`` reads of a collected segment besides the replay: its size."""

    num_steps, num_envs = 1, 6


def _perturb_targets(learner: DDPG) -> None:
    """Targets unlike their online networks, so that using one for the other shows."""
    g = torch.Generator().manual_seed(7)
    with torch.no_grad():
        for p in learner._targets:
            p.add_(0.3 * torch.randn(p.shape, generator=g))


# ----------------------------------------------------------------------------- soft update
def test_soft_update_moves_both_targets_tau_of_the_way(monkeypatch):
    learner = _learner("ddpg.tau=0.3")
    _perturb_targets(learner)
    _feed(learner, monkeypatch, _batch())
    old = [p.detach().clone() for p in learner._targets]
    learner.learn(_Seg(), None, None, None, None, 0.0)
    online = [p.detach() for p in learner._online]
    assert len(old) == len(online) == 12  # 3 layers x (weight, bias) x (actor, critic)
    for t_old, theta, t_new in zip(old, online, learner._targets):
        expected = (0.3 * theta.double() + 0.7 * t_old.double()).float()
        torch.testing.assert_close(t_new, expected, rtol=1e-6, atol=1e-7)
        assert not torch.equal(t_new, t_old) and not torch.equal(t_new, theta)
    # Both targets are the modules' own parameters, not copies.
    actor_t = list(learner.actor_target.parameters())
    critic_t = list(learner.critic_target.parameters())
    assert all(a is b for a, b in zip(learner._targets, actor_t + critic_t))


# ----------------------------------------------------------------------------- OU noise
def test_ou_without_sigma_decays_geometrically_to_mu():
    ou = OrnsteinUhlenbeckNoise(3, 2, sigma=0.0, theta=0.15, dt=0.1, mu=0.5, seed=0)
    x0 = np.array([[2.0, -1.0], [0.5, 0.0], [10.0, 3.0]], np.float32)
    ou.x[...] = x0
    for k in range(1, 201):
        x = ou.sample()
        expected = 0.5 + (x0 - 0.5) * (1.0 - 0.15 * 0.1) ** k
        np.testing.assert_allclose(x, expected, rtol=1e-4, atol=1e-5)
    assert np.abs(x - 0.5).max() < 0.5 * np.abs(x0 - 0.5).max()


def test_ou_stationary_variance_is_sigma_squared_over_two_theta():
    sigma, theta = 0.3, 0.15
    ou = OrnsteinUhlenbeckNoise(2000, 2, sigma=sigma, theta=theta, dt=0.1, seed=1)
    for _ in range(1500):  # (1 - theta dt)^1500 ~ 1e-10: the start is forgotten
        x = ou.sample()
    var = float(x.var())
    assert var == pytest.approx(sigma**2 / (2 * theta), rel=0.08)
    assert ou.stationary_std == pytest.approx(np.sqrt(var), rel=0.05)
    assert abs(float(x.mean())) < 0.05
    # Temporally correlated: one more step keeps most of the state.
    before = x.copy()
    after = ou.sample()
    assert np.corrcoef(before.ravel(), after.ravel())[0, 1] > 0.95


def test_ou_reset_zeroes_only_the_masked_envs():
    ou = OrnsteinUhlenbeckNoise(4, 3, sigma=1.0, seed=0)
    for _ in range(10):
        ou.sample()
    before = ou.x.copy()
    assert (before != 0).all()
    ou.reset(np.array([True, False, True, False]))
    assert (ou.x[[0, 2]] == 0).all()
    assert np.array_equal(ou.x[[1, 3]], before[[1, 3]])
    ou.reset()
    assert (ou.x == 0).all()


def test_noise_is_reproducible_from_its_seed_and_its_state():
    def run(noise, k: int) -> np.ndarray:
        return np.stack([noise.sample().copy() for _ in range(k)])

    for make in (lambda s: OrnsteinUhlenbeckNoise(2, 2, 0.2, seed=s), lambda s: GaussianNoise(2, 2, 0.2, seed=s)):
        a, b, c = make(5), make(5), make(6)
        np.testing.assert_array_equal(run(a, 20), run(b, 20))
        assert not np.array_equal(run(c, 20), run(make(5), 20))
        # Saved halfway, the copy goes on exactly as the original.
        saved = a.state_dict()
        copy = make(99)
        copy.load_state_dict(saved)
        np.testing.assert_array_equal(run(copy, 20), run(a, 20))


# ----------------------------------------------------------------------------- acting
def test_warm_up_actions_are_uniform_in_the_box_and_ignore_the_actor():
    learner = _learner("ddpg.learning_starts=4000", "ddpg.noise=none")
    obs = torch.zeros(2, 3)
    with torch.no_grad():  # an actor that would always answer the upper bound
        learner.actor.net[-1].bias.fill_(100.0)
    acts = torch.cat([learner.act(obs, torch.zeros(2), None)[0] for _ in range(2000)]).numpy()
    assert learner.env_steps == 4000 and acts.shape == (4000, 2) and acts.dtype == np.float32
    lo, hi = ACT.low, ACT.high
    assert (acts >= lo).all() and (acts <= hi).all()
    u = (acts - lo) / (hi - lo)
    for d in range(2):  # each quarter of each dimension gets a quarter of the draws
        counts = np.histogram(u[:, d], bins=4, range=(0, 1))[0] / len(u)
        np.testing.assert_allclose(counts, 0.25, atol=0.03)
    # Past the warm-up the actor acts (here without noise: it is pinned to the upper bound).
    after = learner.act(obs, torch.zeros(2), None)[0]
    torch.testing.assert_close(after, torch.as_tensor(hi).expand(2, 2))


def test_no_gradient_step_before_learning_starts(overrides, tmp_path):
    cfg = build_config(overrides=overrides(
        "algo=ddpg", "env.id=gym:Pendulum-v1", "ddpg.num_steps=4", "ddpg.learning_starts=40",
        "ddpg.batch_size=8", "ddpg.hidden=[16]", "total_steps=256"))
    with Trainer(cfg) as tr:
        learner = tr.learner
        start = [p.detach().clone() for p in [*learner._online, *learner._targets]]
        for k in range(1, 4):  # 16, 32, 48 env steps (4 envs x 4 steps per segment)
            tr.collect()
            metrics = tr.learn(None)
            unchanged = all(torch.equal(a, b) for a, b in zip(start, [*learner._online, *learner._targets]))
            assert len(learner.replay) == 16 * k
            if 16 * k < 40:
                assert learner.grad_steps == 0 and unchanged and "loss/critic" not in metrics
            else:
                assert learner.grad_steps == 16 and not unchanged and "loss/critic" in metrics
        # The warm-up's random actions are in the replay, within Pendulum's bounds of +-2.
        a = learner.replay.actions[:40]
        assert a.shape == (40, 1) and a.abs().max() <= 2.0 and a.std() > 0.5


def test_actions_never_leave_the_box():
    learner = _learner("ddpg.noise_sigma=5.0")  # noise far wider than the Box
    g = torch.Generator().manual_seed(0)
    with torch.no_grad():  # and an actor that saturates either way
        learner.actor.net[-1].weight.normal_(0.0, 50.0, generator=g)
    seen = []
    for t in range(300):
        obs = 5.0 * torch.randn(2, 3, generator=g)
        action, extras, state = learner.act(obs, torch.tensor([float(t % 7 == 0), 0.0]), None)
        assert extras == {} and state is None
        seen.append(action)
        for a in (action, learner.predict(obs, torch.zeros(2), None)[0]):
            env_a = learner.env_action(a)
            assert env_a.dtype == np.float32 and env_a.shape == (2, 2)
            assert (env_a >= ACT.low).all() and (env_a <= ACT.high).all()
        assert (action.numpy() >= ACT.low).all() and (action.numpy() <= ACT.high).all()
    seen = torch.cat(seen)
    # Both bounds are reached, and the noise moves actions off them too.
    for d in range(2):
        assert seen[:, d].min() == ACT.low[d] and seen[:, d].max() == ACT.high[d]
        inside = (seen[:, d] > ACT.low[d]) & (seen[:, d] < ACT.high[d])
        assert inside.float().mean() > 0.05
    # env_action clips whatever it is handed.
    wild = torch.tensor([[-100.0, 100.0], [0.0, -3.0]])
    np.testing.assert_array_equal(learner.env_action(wild), [[-2.0, 5.0], [-1.0, 0.0]])


def test_noise_restarts_with_each_episode():
    learner = _learner("ddpg.noise_dt=0.01")
    obs = torch.zeros(2, 3)
    learner.act(obs, torch.ones(2), None)
    learner.noise.x[...] = 100.0  # a drift far from mu in both envs
    learner.act(obs, torch.tensor([1.0, 0.0]), None)  # env 0 starts an episode
    x = learner.noise.x
    assert np.abs(x[0]).max() < 1.0  # one step from 0: sigma sqrt(dt) eps
    assert (x[1] > 99.0).all()  # env 1 keeps its drift


def test_predict_is_the_actor_without_noise():
    learner = _learner("ddpg.noise_sigma=1.0")
    obs = torch.randn(2, 3)
    a1, _ = learner.predict(obs, torch.ones(2), None, deterministic=False)
    a2, _ = learner.predict(obs, torch.zeros(2), None, deterministic=True)
    assert torch.equal(a1, a2)
    with torch.no_grad():
        torch.testing.assert_close(a1, learner.actor(obs))
    noisy = learner.act(obs, torch.ones(2), None)[0]
    assert not torch.allclose(noisy, a1)


# ----------------------------------------------------------------------------- learning
def _expected_critic_loss(learner: DDPG, batch: dict[str, torch.Tensor], reward: torch.Tensor,
                          gamma: float = 0.9) -> tuple[torch.Tensor, torch.Tensor]:
    """The critic's MSE against the targets' bootstrap, and the target itself."""
    with torch.no_grad():
        next_q = learner.critic_target(batch["next_obs"], learner.actor_target(batch["next_obs"]))
        target = reward + gamma * (1.0 - batch["terminated"]) * next_q
        q = learner.critic(batch["obs"], batch["actions"])
    return ((q - target) ** 2).mean(), target


def test_critic_target_uses_the_target_networks_and_cuts_at_terminations(monkeypatch):
    learner = _learner()
    _perturb_targets(learner)
    batch = _batch()
    _feed(learner, monkeypatch, batch)
    expected, target = _expected_critic_loss(learner, batch, batch["rewards"])
    term = batch["terminated"] == 1
    # Terminated rows take the reward alone; the others (a truncation among them) bootstrap.
    assert torch.equal(target[term], batch["rewards"][term])
    assert ((target[~term] - batch["rewards"][~term]).abs() > 1e-4).all()
    # The online networks in place of the targets would give another loss, and so would a
    # learner that ignored terminations.
    with torch.no_grad():
        online_next = learner.critic(batch["next_obs"], learner.actor(batch["next_obs"]))
        target_next = learner.critic_target(batch["next_obs"], learner.actor_target(batch["next_obs"]))
        q = learner.critic(batch["obs"], batch["actions"])
    r, alive = batch["rewards"], 1.0 - batch["terminated"]
    for wrong_target in (r + 0.9 * alive * online_next, r + 0.9 * target_next):
        wrong = ((q - wrong_target) ** 2).mean()
        assert abs(float(wrong) - float(expected)) > 1e-3 * float(expected)

    before = [p.detach().clone() for p in learner.critic.parameters()]
    metrics = learner.learn(_Seg(), None, None, None, None, 0.0)
    assert metrics["loss/critic"] == pytest.approx(float(expected), rel=1e-5)
    assert metrics["ddpg/q_mean"] == pytest.approx(float(q.mean()), rel=1e-5, abs=1e-7)
    assert any(not torch.equal(a, b) for a, b in zip(before, learner.critic.parameters()))


@pytest.mark.parametrize("use_intrinsic", [True, False])
def test_intrinsic_reward_is_mixed_into_the_critic_target(use_intrinsic, monkeypatch):
    learner = _learner("intrinsic.ext_coef=2.0", "intrinsic.int_coef=0.5", use_intrinsic=use_intrinsic)
    batch = _batch()
    _feed(learner, monkeypatch, batch)
    mixed = 2.0 * batch["rewards"] + (0.5 * batch["int_rewards"] if use_intrinsic else 0.0)
    expected, _ = _expected_critic_loss(learner, batch, mixed)
    other, _ = _expected_critic_loss(learner, batch, batch["rewards"] + batch["int_rewards"])
    assert abs(float(other) - float(expected)) > 1e-3
    metrics = learner.learn(_Seg(), None, None, None, None, 0.0)
    assert metrics["loss/critic"] == pytest.approx(float(expected), rel=1e-5)


def test_actor_climbs_the_critic(monkeypatch):
    learner = _learner("ddpg.optimizer=adam", "ddpg.actor_lr=1e-2", "ddpg.critic_lr=0.0")
    batch = _batch()
    _feed(learner, monkeypatch, batch)
    critic = [p.detach().clone() for p in learner.critic.parameters()]

    def q_of_actor() -> float:
        with torch.no_grad():
            return float(learner.critic(batch["obs"], learner.actor(batch["obs"])).mean())

    start = q_of_actor()
    losses = [learner.learn(_Seg(), None, None, None, None, 0.0)["loss/actor"] for _ in range(30)]
    # With the critic held (lr 0), the actor's steps raise Q(s, pi(s)), and loss/actor is -Q.
    assert q_of_actor() > start and losses[-1] < losses[0]
    assert losses[0] == pytest.approx(-start, rel=1e-5, abs=1e-7)
    assert all(torch.equal(a, b) for a, b in zip(critic, learner.critic.parameters()))


def test_gradient_steps_default_to_the_transitions_collected(monkeypatch):
    learner = _learner()
    _feed(learner, monkeypatch, _batch())
    learner.section.gradient_steps = None

    class Seg:
        num_steps, num_envs = 3, 2

    learner.learn(Seg(), None, None, None, None, 0.0)
    assert learner.grad_steps == 6
    learner.section.gradient_steps = 2
    learner.learn(Seg(), None, None, None, None, 0.0)
    assert learner.grad_steps == 8


def test_rmsprop_is_table_1s_default():
    from explab.agents.ddpg import DDPGConfig

    sec = DDPGConfig()
    assert (sec.optimizer, sec.actor_lr, sec.critic_lr, sec.tau, sec.gamma, sec.batch_size,
            sec.learning_starts, sec.hidden) == ("rmsprop", 3e-4, 3e-4, 0.001, 0.99, 64, 10_000, [200, 200])
    learner = _learner("ddpg.optimizer=rmsprop")
    assert isinstance(learner.actor_optimizer, torch.optim.RMSprop)
    assert isinstance(learner.critic_optimizer, torch.optim.RMSprop)
    assert learner.critic_optimizer.param_groups[0]["foreach"] is True
    assert isinstance(_learner("ddpg.optimizer=adam").actor_optimizer, torch.optim.Adam)


# ----------------------------------------------------------------------------- replay
def test_replay_holds_pendulum_transitions_with_true_successors(overrides, tmp_path):
    """Every stored transition obeys Pendulum's dynamics for its stored (float, clipped)
    action, which a reset observation in place of a truncated episode's final one would break;
    Pendulum only truncates, so nothing is marked terminated."""
    cfg = build_config(overrides=overrides(
        "algo=ddpg", "env.id=gym:Pendulum-v1", "ddpg.num_steps=16", "ddpg.learning_starts=64",
        "ddpg.batch_size=8", "ddpg.hidden=[16]", "total_steps=256"))
    with Trainer(cfg) as tr:
        for _ in range(3):
            tr.collect()
            tr.learn(None)
        rb = tr.learner.replay
        n = len(rb)
        assert n == 3 * 4 * 16 and rb.actions.dtype == torch.float32
        s, s2, u = rb.obs[:n].double(), rb.next_obs[:n].double(), rb.actions[:n, 0].double()
        th, thdot = torch.atan2(s[:, 1], s[:, 0]), s[:, 2]
        new_thdot = (thdot + (3 * 10.0 / 2 * torch.sin(th) + 3.0 * u) * 0.05).clamp(-8, 8)
        new_th = th + new_thdot * 0.05
        torch.testing.assert_close(s2[:, 2], new_thdot, atol=1e-4, rtol=0)
        torch.testing.assert_close(s2[:, 0], torch.cos(new_th), atol=1e-4, rtol=0)
        torch.testing.assert_close(s2[:, 1], torch.sin(new_th), atol=1e-4, rtol=0)
        assert rb.terminated[:n].sum() == 0
        # 10-step episodes (env.max_episode_steps): the last segment held truncations.
        assert tr.buffer.truncated.sum() >= 4


# ----------------------------------------------------------------------------- resume
def test_stopped_and_resumed_run_equals_an_unbroken_one(overrides, tmp_path):
    extra = ("algo=ddpg", "env.id=gym:MountainCarContinuous-v0", "env.max_episode_steps=30",
             "ddpg.num_steps=2", "ddpg.learning_starts=20", "ddpg.batch_size=8", "ddpg.hidden=[16]",
             "ddpg.buffer_size=64", "total_steps=200")
    with Trainer(build_config(overrides=overrides(*extra, f"run_root={tmp_path / 'a'}"))) as whole:
        whole.train()
        ref = whole.learner.state_dict()
    cfg = build_config(overrides=overrides(*extra, f"run_root={tmp_path / 'b'}"))
    with Trainer(cfg) as part:
        part.train(stop_at_step=104)  # past the warm-up, after the replay has wrapped
    with Trainer(cfg, run_dir=part.run_dir, resume=True) as resumed:
        assert resumed.learner.env_steps == 104 and len(resumed.learner.replay) == 64
        resumed.train()
        got = resumed.learner.state_dict()
    for key in ("actor", "critic", "actor_target", "critic_target"):
        for name in ref[key]:
            assert torch.equal(ref[key][name], got[key][name]), (key, name)
    for name in ("obs", "actions", "rewards", "next_obs"):
        assert torch.equal(ref["replay"][name], got["replay"][name]), name
    np.testing.assert_array_equal(ref["noise"]["x"], got["noise"]["x"])
    assert ref["rng"] == got["rng"] and ref["grad_steps"] == got["grad_steps"] > 0


def test_a_ddpg_run_loads_and_predicts(overrides, tmp_path):
    import explab

    cfg = build_config(overrides=overrides(
        "algo=ddpg", "env.id=gym:Pendulum-v1", "ddpg.learning_starts=16", "ddpg.hidden=[16]",
        "ddpg.batch_size=8", "total_steps=64", "checkpoint_every_steps=32"))
    with Trainer(cfg) as tr:
        tr.train()
    agent = explab.load(tr.run_dir)
    obs = np.array([1.0, 0.0, 0.5], np.float32)
    action, _ = agent.predict(obs, deterministic=True)
    assert action.shape == (1,) and action.dtype == np.float32 and -2.0 <= action[0] <= 2.0
    with torch.no_grad():
        expected = tr.learner.actor(torch.from_numpy(obs[None]))[0].numpy()
    np.testing.assert_array_equal(action, expected)


def test_warm_start_takes_all_four_networks_and_nothing_else(overrides, tmp_path):
    from explab.training.checkpoint import load_checkpoint

    base = ("algo=ddpg", "env.id=gym:Pendulum-v1", "ddpg.learning_starts=8", "ddpg.hidden=[16]",
            "ddpg.batch_size=8", "total_steps=64")
    with Trainer(build_config(overrides=overrides(*base)), run_dir=tmp_path / "src") as src:
        src.train()
    saved = load_checkpoint(tmp_path / "src" / "checkpoints" / "latest.pt")["learner"]
    with Trainer(build_config(overrides=overrides(*base, f"init_from={tmp_path / 'src'}")), run_dir=tmp_path / "warm") as warm:
        learner = warm.learner
        for key in ("actor", "critic", "actor_target", "critic_target"):
            own = getattr(learner, key).state_dict()
            assert all(torch.equal(own[k], saved[key][k]) for k in own), key
        assert len(learner.replay) == 0 and learner.env_steps == 0 and learner.grad_steps == 0
        assert not learner.actor_optimizer.state and (learner.noise.x == 0).all()


# ----------------------------------------------------------------------------- config
def test_ddpg_on_discrete_actions_is_one_clear_error(overrides):
    cfg = build_config(overrides=overrides("algo=ddpg", "env.id=minigrid:MiniGrid-Empty-5x5-v0"))
    with pytest.raises(ConfigError) as info:
        Trainer(cfg)
    assert "algo=ddpg needs Box actions" in str(info.value) and "algo=dqn or ppo" in str(info.value)


@pytest.mark.parametrize(("override", "needle"), [
    ("ddpg.tau=0", "ddpg.tau"), ("ddpg.tau=1.5", "ddpg.tau"), ("ddpg.batch_size=0", "ddpg.batch_size"),
    ("ddpg.gradient_steps=0", "ddpg.gradient_steps"), ("ddpg.noise=pink", "ddpg.noise"),
    ("ddpg.optimizer=sgd", "ddpg.optimizer"), ("ddpg.actor_lr=-1", "ddpg.actor_lr"),
    ("ddpg.hidden=[]", "ddpg.hidden"), ("ddpg.buffer_size=4", "ddpg.buffer_size"),
    ("model.core=lstm", "model.core"), ("ddpg.gamma=1.5", "ddpg.gamma"),
    ("ddpg.max_grad_norm=0", "ddpg.max_grad_norm"),
])
def test_bad_ddpg_settings_are_one_clear_error(override, needle):
    with pytest.raises(ConfigError) as info:
        build_config(overrides=["algo=ddpg", "env.id=gym:Pendulum-v1", "env.num_envs=8", override])
    assert needle in str(info.value)


# ----------------------------------------------------------------------------- learns
# Pendulum in 8k steps (45-70 s on one shared core). A random or untrained policy scores about
# -1200 to -1500. Over seeds 0-2 the evaluations at 2k/4k/6k/8k steps were -1461/-923/-148/-166,
# -1405/-640/-268/-216 and -1452/-1224/-152/-171; with the actor frozen (ddpg.actor_lr=0) the
# best of 10k steps was -1145, with the reward's sign flipped (then intrinsic.ext_coef=-1, now a config error) -1427.
LEARN = [
    "algo=ddpg", "env.id=gym:Pendulum-v1", "env.num_envs=1", "ddpg.hidden=[64,64]",
    "ddpg.optimizer=adam", "ddpg.actor_lr=1e-3", "ddpg.critic_lr=1e-3", "ddpg.tau=0.005",
    "ddpg.learning_starts=1000", "ddpg.batch_size=64", "total_steps=8000",
    "eval.every_steps=2000", "eval.episodes=10", "eval.num_envs=10", "eval.deterministic=true",
    "checkpoint_every_steps=0", "progress=false", "tensorboard=false", "torch_threads=1",
]


def _eval_returns(tmp_path, name: str, *extra: str) -> list[float]:
    return eval_returns(LEARN, tmp_path, name, *extra)


@pytest.mark.slow
def test_ddpg_learns_pendulum(tmp_path):
    returns = _eval_returns(tmp_path, "ok")
    assert len(returns) == 4
    assert returns[0] < -900, returns  # 1k gradient steps in: not yet
    assert max(returns) > -400 and returns[-1] > -600, returns
