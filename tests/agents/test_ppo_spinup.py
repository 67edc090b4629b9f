"""PPO as OpenAI Spinning Up runs it (the thesis's PPO): a separate critic with its own Adam,
frozen actor layers, the actor's passes stopped by the KL, then the critic's own passes."""

from __future__ import annotations

import pytest
import torch
from helpers import assert_resume_matches

from explab.config import build_config
from explab.errors import ConfigError
from explab.training import Trainer
from explab.training.checkpoint import load_checkpoint
from explab.training.trainer import CHECKPOINT


def _tiny(root, *extra: str) -> list[str]:
    """CartPole with small nets and 4 x 32-step rollouts: updates in milliseconds."""
    return [
        "env.id=gym:CartPole-v1", "env.num_envs=4", "ppo.num_steps=32", "ppo.epochs=2",
        "ppo.num_minibatches=2", "model.hidden=[16,16]", "eval.every_steps=0", "eval.episodes=2",
        "eval.num_envs=2", "checkpoint_every_steps=0", "progress=false", "tensorboard=false",
        f"run_root={root}", *extra,
    ]


SPINUP = ("model.separate_critic=true", "ppo.critic_lr=1e-3", "ppo.critic_epochs=3",
          "ppo.target_kl=0.01", "ppo.kl_stop_factor=1.5", "ppo.ent_coef=0", "ppo.clip_vloss=false")


def _run(cfg, run_dir=None, tr: Trainer | None = None) -> tuple[Trainer, list[dict[str, float]]]:
    """Train to the end; the trainer (closed) and what each update returned."""
    tr = tr or Trainer(cfg, run_dir=run_dir)
    rows: list[dict[str, float]] = []
    update = tr.learner.update

    def recorded(*args, **kwargs):
        rows.append(update(*args, **kwargs))
        return rows[-1]

    tr.learner.update = recorded
    try:
        tr.train()
    finally:
        tr.close()
    return tr, rows


def _snapshot(module: torch.nn.Module) -> dict[str, torch.Tensor]:
    return {k: v.detach().clone() for k, v in module.named_parameters()}


def test_separate_critic_has_disjoint_parameters_and_its_own_adam(tmp_path):
    cfg = build_config(overrides=_tiny(tmp_path, *SPINUP, "ppo.lr=3e-4", "total_steps=256"))
    with Trainer(cfg) as tr:
        policy, learner = tr.learner.policy, tr.learner
        actor = {id(p) for p in policy.actor_parameters()}
        critic = {id(p) for p in policy.critic_parameters()}
        assert actor and critic and not actor & critic
        assert actor | critic == {id(p) for p in policy.parameters()}
        # both value heads read the critic's own encoder; the actor head the actor's
        assert {id(p) for p in policy.critic_encoder.parameters()} <= critic
        assert {id(p) for m in (policy.critic_ext, policy.critic_int) for p in m.parameters()} <= critic
        assert {id(p) for m in (policy.encoder, policy.actor) for p in m.parameters()} <= actor

        def ids(opt):
            return {id(p) for g in opt.param_groups for p in g["params"]}

        assert ids(learner.optimizer) == actor and ids(learner.critic_optimizer) == critic
        assert learner.optimizer.param_groups[0]["lr"] == pytest.approx(3e-4)
        assert learner.critic_optimizer.param_groups[0]["lr"] == pytest.approx(1e-3)
        # the default (shared) policy keeps its checkpoint shape: no critic encoder
        shared = build_config(overrides=_tiny(tmp_path, "name=shared"))
        keys = Trainer(shared).learner.policy.state_dict().keys()
        assert not any(k.startswith("critic_encoder") for k in keys)
        assert set(policy.state_dict()) - set(keys) == {k for k in policy.state_dict() if k.startswith("critic_encoder.")}


def test_critic_lr_anneals_with_the_actors(tmp_path):
    cfg = build_config(overrides=_tiny(tmp_path, *SPINUP, "ppo.anneal_lr=true", "total_steps=256"))
    tr, _ = _run(cfg)
    # the last update (progress 1/2) decays both rates by the same factor
    assert tr.learner.critic_optimizer.param_groups[0]["lr"] == pytest.approx(1e-3 * 0.5)
    assert tr.learner.optimizer.param_groups[0]["lr"] == pytest.approx(cfg.ppo.lr * 0.5)


@pytest.mark.parametrize("extra", [SPINUP, (), ("algo=a2c", "model.separate_critic=true", "a2c.num_steps=32")],
                         ids=["ppo_separate", "ppo_shared", "a2c_separate"])
def test_frozen_actor_layers_stay_equal_while_the_rest_trains(tmp_path, extra):
    cfg = build_config(overrides=_tiny(tmp_path, *extra, "model.freeze_actor_layers=1", "ppo.lr=1e-2",
                                       "a2c.lr=1e-2", "total_steps=512"))
    tr = Trainer(cfg)
    policy = tr.learner.policy
    first = policy.encoder.net[0]  # the actor's first Linear layer
    frozen = {id(first.weight), id(first.bias)}
    assert not first.weight.requires_grad and not first.bias.requires_grad
    in_optim = {id(p) for opt, _ in tr.learner.scheduled_optimizers() for g in opt.param_groups for p in g["params"]}
    assert not frozen & in_optim
    assert {id(p) for p in policy.parameters() if p.requires_grad} == in_optim
    before = _snapshot(policy)
    tr, rows = _run(cfg, tr=tr)  # 4 updates
    after = _snapshot(tr.learner.policy)
    assert len(rows) == 4
    for name in before:
        if name.startswith("critic_int."):
            continue  # trained only with a bonus
        same = torch.equal(before[name], after[name])
        assert same == name.startswith("encoder.net.0."), name


def test_frozen_prefix_of_a_cnn_includes_its_convolutions(tmp_path):
    cfg = build_config(overrides=[
        "env.id=minigrid:MiniGrid-Empty-5x5-v0", "model.hidden=[16,16]", "model.freeze_actor_layers=1",
        "env.num_envs=2", "ppo.num_steps=8", "progress=false", "tensorboard=false", f"run_root={tmp_path}"])
    with Trainer(cfg) as tr:
        frozen = [n for n, p in tr.learner.policy.named_parameters() if not p.requires_grad]
    assert frozen == [*(f"encoder.conv.{i}.{w}" for i in (0, 2, 4) for w in ("weight", "bias")),
                      "encoder.head.0.weight", "encoder.head.0.bias"]


def test_kl_stop_ends_the_actors_passes_early_and_logs_how_many_ran(tmp_path):
    cfg = build_config(overrides=_tiny(tmp_path, *SPINUP, "ppo.lr=0.05", "ppo.epochs=80",
                                       "ppo.num_minibatches=1", "ppo.critic_epochs=80", "total_steps=384"))
    _, rows = _run(cfg)
    iters = [r["ppo/actor_iters"] for r in rows]
    assert all(1 <= i < 80 for i in iters), iters
    assert all(r["ppo/critic_iters"] == 80 for r in rows)  # the KL does not stop the critic
    # without a target, all 80 run
    cfg = build_config(overrides=_tiny(tmp_path, *SPINUP, "ppo.target_kl=none", "ppo.epochs=80",
                                       "ppo.num_minibatches=1", "total_steps=128", "name=nokl"))
    assert [r["ppo/actor_iters"] for r in _run(cfg)[1]] == [80]


def _count_steps(opt: torch.optim.Optimizer, counts: dict[str, int], key: str) -> None:
    step = opt.step

    def counted(*args, **kwargs):
        counts[key] += 1
        return step(*args, **kwargs)

    opt.step = counted


@pytest.mark.parametrize("critic_epochs", [5, None])
def test_critic_epochs_trains_the_critic_that_many_passes(tmp_path, critic_epochs):
    extra = ("model.separate_critic=true", "ppo.critic_lr=1e-3", f"ppo.critic_epochs={critic_epochs}",
             "ppo.epochs=3", "ppo.num_minibatches=2", "total_steps=256")
    cfg = build_config(overrides=_tiny(tmp_path, *extra))
    tr = Trainer(cfg)
    counts = {"actor": 0, "critic": 0}
    _count_steps(tr.learner.optimizer, counts, "actor")
    _count_steps(tr.learner.critic_optimizer, counts, "critic")
    critic_before = [p.detach().clone() for p in tr.learner.policy.critic_parameters()]
    try:
        tr.train()  # 2 updates
    finally:
        tr.close()
    assert counts["actor"] == 2 * 3 * 2
    # its own passes after the actor's; unset, it steps with the actor on the joint loss
    assert counts["critic"] == 2 * (critic_epochs or 3) * 2
    assert any(not torch.equal(a, b) for a, b in zip(critic_before, tr.learner.policy.critic_parameters()))


def test_spinup_run_resumes_exactly(tmp_path):
    cfg = build_config(overrides=_tiny(tmp_path, *SPINUP, "model.freeze_actor_layers=1",
                                       "total_steps=512", "checkpoint_every_steps=256"))
    assert_resume_matches(cfg, tmp_path, 256)
    ck = load_checkpoint(tmp_path / "split" / CHECKPOINT)["learner"]
    assert "critic_optimizer" in ck and ck["critic_optimizer"]["state"]


@pytest.mark.parametrize(("extra", "words"), [
    (("model.separate_critic=true", "model.core=lstm", "ppo.num_minibatches=1"), ["model.separate_critic", "lstm"]),
    (("model.freeze_actor_layers=3",), ["model.freeze_actor_layers", "2 hidden layers"]),
    (("model.freeze_actor_layers=-1",), ["model.freeze_actor_layers", ">= 0"]),
    (("ppo.critic_lr=1e-3",), ["ppo.critic_lr", "model.separate_critic"]),
    (("ppo.critic_epochs=80",), ["ppo.critic_epochs", "model.separate_critic"]),
    (("model.separate_critic=true", "ppo.critic_epochs=0"), ["ppo.critic_epochs", "positive"]),
    (("ppo.kl_stop_factor=0",), ["ppo.kl_stop_factor", "positive"]),
    (("algo=dqn", "model.freeze_actor_layers=1"), ["model.freeze_actor_layers", "dqn"]),
    (("algo=dqn", "model.separate_critic=true"), ["model.separate_critic", "dqn"]),
])
def test_bad_combinations_are_config_errors(tmp_path, extra, words):
    with pytest.raises(ConfigError) as info:
        build_config(overrides=_tiny(tmp_path, *extra))
    assert all(w in str(info.value) for w in words), str(info.value)


@pytest.mark.slow
def test_spinup_ppo_learns_cartpole(tmp_path):
    # The thesis's PPO (Spinning Up's loop): 80 full-batch actor steps stopped at KL > 1.5 x
    # 0.01, then 80 critic steps, Adam 3e-4 / 1e-3, [64, 64] actor and critic, no entropy
    # bonus, no value or gradient clipping, on 4 x 500-step rollouts. Seeds 0-2 reached 239,
    # 358 and 217 after 8k steps (eval/return, 10 greedy episodes). A random policy balances
    # about 22 steps; with the advantages' sign inverted seeds 0-1 score 9, with ppo.lr=0 16.
    cfg = build_config(overrides=[
        "env.id=gym:CartPole-v1", "env.num_envs=4", "ppo.num_steps=500", "model.hidden=[64,64]",
        "model.separate_critic=true", "ppo.epochs=80", "ppo.num_minibatches=1", "ppo.lr=3e-4",
        "ppo.critic_lr=1e-3", "ppo.critic_epochs=80", "ppo.target_kl=0.01", "ppo.kl_stop_factor=1.5",
        "ppo.ent_coef=0", "ppo.clip_vloss=false", "ppo.anneal_lr=false", "ppo.max_grad_norm=none",
        "total_steps=8000", "eval.every_steps=0", "eval.episodes=10", "eval.num_envs=5",
        "eval.deterministic=true", "progress=false", "tensorboard=false", "checkpoint_every_steps=0",
        f"run_root={tmp_path}"])
    with Trainer(cfg) as tr:
        assert tr.train()["eval/return"] > 100


def test_ppo_optimizer_rmsprop_for_actor_and_critic(tmp_path):
    """Seed 002's Table 1 trains pi and V with RMSprop: ppo.optimizer picks it for both."""
    from explab.config import build_config
    from explab.training import Trainer

    cfg = build_config(None, None, [
        "env.id=gym:Pendulum-v1", "env.num_envs=2", "ppo.num_steps=32", "ppo.num_minibatches=2",
        "ppo.optimizer=rmsprop", "model.separate_critic=true", "ppo.critic_lr=1e-3",
        "total_steps=128", "eval.episodes=0", "progress=false", "tensorboard=false",
        f"run_root={tmp_path}"])
    with Trainer(cfg) as tr:
        opts = [tr.learner.optimizer, tr.learner.critic_optimizer]
        assert all(isinstance(o, torch.optim.RMSprop) for o in opts)
        assert [o.param_groups[0]["lr"] for o in opts] == [cfg.ppo.lr, 1e-3]
        before = [p.detach().clone() for p in tr.learner.policy.parameters()]
        tr.train()
        assert any(not torch.equal(a, b) for a, b in zip(before, tr.learner.policy.parameters()))
