"""Named configs. A preset is a partial config dict; anything it leaves out keeps its default.

The ``thesis-*`` presets follow the RND thesis (Walsh, University of Bath, 2024, Appendix A): RGB partial views
through its CNN (32/64 channels, kernels 8/4, strides 4/2), [64, 64] hidden layers, gamma
0.99, lambda 0.95, clip 0.2, intrinsic weight 0.2 against 0.8 extrinsic, predictor learning
rate 1e-4, layout seed 1, 800k steps, evaluation every 20k steps over 50 episodes.
"""

from __future__ import annotations

import copy
from typing import Any

from explab.errors import ConfigError

_DEMO_ENV = "minigrid:MiniGrid-MultiRoom-N4-S5-v1"

_DEMO_COMMON: dict[str, Any] = {
    "total_steps": 300_000,
    "env": {"id": _DEMO_ENV, "num_envs": 16},
    "minigrid": {"obs": "symbolic", "layout_seed": 1},
    "ppo": {"num_steps": 128, "lr": 5e-4, "ent_coef": 0.01, "num_minibatches": 4, "epochs": 4},
    "eval": {"every_steps": 25_000, "episodes": 50, "num_envs": 10},
}


# The RND thesis (Walsh, MSc, University of Bath, 2024), Appendix A. Every agent sees the RGB partial view (7 x 7 cells of
# 8 px) through the thesis's fixed, untrained CNN (minigrid.features=thesis_cnn: 32 and 64
# channels, kernels 8 and 4, strides 4 and 2, seeded by the run's seed), and only its
# flattened features: each network is an MLP on them.
THESIS_EVAL: dict[str, Any] = {"every_steps": 25_000, "episodes": 50, "num_envs": 10}

_THESIS_ENV: dict[str, Any] = {
    "minigrid": {"obs": "rgb", "layout_seed": 1, "features": "thesis_cnn"},
    "model": {"encoder": "mlp", "hidden": [64, 64]},
    "eval": THESIS_EVAL,
}

#: the thesis's agents as config fragments (its Appendix A), and explab's own tuned PPO + RND
THESIS_AGENTS: dict[str, dict[str, Any]] = {
    "random": {"algo": "random", "env": {"num_envs": 8}},
    # Mnih et al.'s DQN as Appendix A.2.1 sets it: replay 10k, batch 250, target copy every
    # 100 steps, epsilon 1.0 decayed by 0.999 per step to 0.01, gamma 0.95, Huber loss, Adam
    # 1e-3, [64, 64]; vanilla (not double) targets. The thesis trains after every step of one
    # env; here 4 envs step together and one gradient step follows each of their steps (a
    # quarter of its replay ratio, four times faster), and learning starts with one batch.
    "dqn": {"algo": "dqn", "env": {"num_envs": 4},
            "dqn": {"lr": 1e-3, "gamma": 0.95, "buffer_size": 10_000, "batch_size": 250,
                    "learning_starts": 250, "target_update_every": 100, "num_steps": 1,
                    "gradient_steps": 1, "eps_start": 1.0, "eps_end": 0.01, "eps_decay": 0.999,
                    "double": False}},
    # OpenAI Spinning Up's PPO (A.1.3, A.2.2): separate actor and critic of [64, 64], Adam
    # 3e-4 and 1e-3, 80 full-batch actor iterations (stopped once the KL passes 1.5 x 0.01)
    # then 80 critic ones, on batches of Spinning Up's 4,000 steps (8 envs x 500), clip 0.2,
    # gamma 0.99, lambda 0.95, normalised advantages, no entropy bonus, no value clipping,
    # no learning-rate decay.
    "ppo": {"algo": "ppo", "env": {"num_envs": 8},
            "model": {"separate_critic": True},
            "ppo": {"num_steps": 500, "lr": 3e-4, "critic_lr": 1e-3, "epochs": 80,
                    "critic_epochs": 80, "num_minibatches": 1, "clip_coef": 0.2, "gamma": 0.99,
                    "gae_lambda": 0.95, "target_kl": 0.01, "kl_stop_factor": 1.5,
                    "ent_coef": 0.0, "clip_vloss": False, "anneal_lr": False,
                    "max_grad_norm": None}},
    # A.1.4, A.2.3: that PPO with RND, intrinsic weight 0.2 against 0.8 extrinsic, predictor
    # and target [64, 64] (64 outputs: the thesis does not say), Adam 1e-4, 80 full-batch
    # predictor iterations on every sample of the batch. The observation normaliser starts
    # from one batch of random steps (500 per env; B.3's M, which the thesis does not give:
    # Burda et al.'s 50 rollouts would be 200k random steps at this rollout length).
    "rnd": {"intrinsic": {"method": "rnd", "ext_coef": 0.8, "int_coef": 0.2, "warmup_steps": 500,
                          "rnd": {"lr": 1e-4, "hidden": [64, 64], "embed_dim": 64, "epochs": 80,
                                  "num_minibatches": 1, "update_proportion": 1.0}}},
    # The spine's PPO + RND on the same views and protocol (16 envs x 128 steps, 4 epochs of 4
    # minibatches, lr 5e-4, entropy 0.01, RND mixed 1 : 1): the first candidate for explab's
    # tuned agent, kept so the tuning runs in docs/results.md can be rerun. In no study.
    "rnd-spine": {"algo": "ppo", "env": {"num_envs": 16},
                  "ppo": {"num_steps": 128, "lr": 5e-4, "ent_coef": 0.01, "epochs": 4,
                          "num_minibatches": 4},
                  "intrinsic": {"method": "rnd", "ext_coef": 1.0, "int_coef": 1.0, "warmup_steps": 128,
                                "rnd": {"hidden": [64, 64], "embed_dim": 64}}},
}
THESIS_AGENTS["rnd"] = {**copy.deepcopy(THESIS_AGENTS["ppo"]), **THESIS_AGENTS["rnd"]}
# explab's own PPO + RND: the thesis's, with an entropy bonus of 0.01. Without it the policy
# can settle before the bonus has drawn it through the second door of sequential rooms (the
# thesis's settings gave 0.89 and 0.17 in seeds 0 and 1, this 0.91 and 0.93). The spine's
# PPO (16 envs x 128 steps, 4 epochs) with RND mixed 1 : 1 was tried first and never solved
# that task on these views in 12 runs ("rnd-spine"; docs/results.md, "The RND thesis").
THESIS_AGENTS["rnd-tuned"] = copy.deepcopy(THESIS_AGENTS["rnd"])
THESIS_AGENTS["rnd-tuned"]["ppo"]["ent_coef"] = 0.01


def thesis_preset(env_id: str, agent: str, steps: int) -> dict[str, Any]:
    """A thesis agent on one of its environments, as a preset."""
    from explab.config import deep_merge

    preset = deep_merge(copy.deepcopy(_THESIS_ENV), copy.deepcopy(THESIS_AGENTS[agent]))
    preset["total_steps"] = steps
    preset.setdefault("env", {})["id"] = env_id
    return preset


# The fastest way to train on a built-in MiniGrid id: envpool's C++ envs, the symbolic view, a
# flat MLP and a small RND (the thesis's [64, 64] layers). The layout changes every episode
# on this backend, as envpool draws it from each env's own random stream.
_FAST: dict[str, Any] = {
    "total_steps": 2_000_000,
    "env": {"id": "minigrid:MiniGrid-DoorKey-6x6-v0", "num_envs": 32},
    "minigrid": {"backend": "envpool", "obs": "symbolic", "layout_seed": None},
    "model": {"encoder": "mlp", "hidden": [64, 64]},
    "ppo": {"num_steps": 128, "lr": 5e-4, "num_minibatches": 4, "epochs": 4},
    "eval": {"every_steps": 100_000, "episodes": 50, "num_envs": 10},
}

# Classic control: the second suite and the other learners, each on a task it is known to solve.
_CARTPOLE_EVAL = {"every_steps": 10_000, "episodes": 20, "num_envs": 10, "deterministic": True}
# MountainCarContinuous, shared by PPO and PPO + ICM so that the bonus is the only difference.
# The PPO settings are CleanRL's ppo_continuous_action ones (lr 3e-4, gamma 0.99, lambda 0.95,
# 10 epochs, no entropy bonus, grad clip 0.5, std 1 to start) over 8 envs x 256 steps. CleanRL
# normalises observations by running statistics (and rewards, which is not done here); here
# gym.scale_obs maps them onto [-1, 1] by the space's bounds instead (fixed, so the probe and a
# resume need no statistics). Without it the velocity
# (+-0.07) hardly reaches either MLP: on raw observations ICM stayed at a return of 0 in all of
# seeds 0-3. Scaled, ICM reached the flag (eval return >= 90) by 41k steps in all four and
# ended at 92 on average, while plain PPO settles on standing still, return 0, in all four
# (the action penalty shrinks its std before a random walk finds the flag; ppo.ent_coef=0.01
# did not change that in seeds 0 and 1). See benchmarks/mountaincar_sweep.py.
_MOUNTAINCAR: dict[str, Any] = {
    "total_steps": 300_000,
    "env": {"id": "gym:MountainCarContinuous-v0", "num_envs": 8},
    "gym": {"scale_obs": True},
    "model": {"encoder": "mlp", "hidden": [64, 64], "log_std_init": 0.0},
    "ppo": {"num_steps": 256, "lr": 3e-4, "gamma": 0.99, "gae_lambda": 0.95, "epochs": 10,
            "num_minibatches": 8, "ent_coef": 0.0, "max_grad_norm": 0.5},
    "eval": {"every_steps": 20_000, "episodes": 10, "num_envs": 10, "deterministic": True},
}

# Seed 002's 7-DOF arm (arm: suite), Table 1: networks [200, 200], RMSprop 3e-4, batch 64,
# gamma 0.99, clip 0.2, 600k steps; an "iteration" of 5 training episodes (2,500 steps) is
# followed by 10 evaluation episodes. PPO collects 5 envs x 512 steps (2,560, the nearest
# batch that 64-sample minibatches divide) and takes 10 epochs (Table 1 is silent; Schulman
# et al.'s MuJoCo setting); a separate critic (the table's own value network); the rewards
# scaled by their return's std (normalize_reward: the dense reward's returns are ~ -1,000;
# without it the value loss stayed in the thousands and no evaluation of seed 0 reached the
# ball in 220k steps, with it every one did from 72k on). The Gaussian's std starts at 1.
_ARM_EVAL = {"every_steps": 2_500, "episodes": 10, "num_envs": 10, "deterministic": False}
_ARM_PPO: dict[str, Any] = {
    "total_steps": 600_000,
    "env": {"id": "arm:Reach", "num_envs": 5},
    "model": {"encoder": "mlp", "hidden": [200, 200], "separate_critic": True},
    "ppo": {"num_steps": 512, "lr": 3e-4, "optimizer": "rmsprop", "gamma": 0.99, "gae_lambda": 0.95,
            "epochs": 10, "num_minibatches": 40, "clip_coef": 0.2, "ent_coef": 0.0, "anneal_lr": False},
    "normalize_reward": True,
    "eval": _ARM_EVAL,
    "checkpoint_every_steps": 50_000,
}
# DDPG as Table 1 sets it (its section's defaults: RMSprop 3e-4 for both networks, tau 0.001,
# batch 64, 10k random warm-up steps, OU noise, [200, 200]); one env, 50 steps then 50
# gradient steps (one per transition, as one per step would be, with less overhead).
_ARM_DDPG: dict[str, Any] = {
    "algo": "ddpg", "total_steps": 600_000,
    "env": {"id": "arm:Reach", "num_envs": 1},
    "ddpg": {"num_steps": 50},
    "log_every_steps": 2_500,
    "eval": _ARM_EVAL,
    "checkpoint_every_steps": 50_000,
}
# ICM-PPO (Table 1 and its 3.1): the state is its own feature space (beta 1, no inverse
# model), a forward model of [200, 200] trained with RMSprop 3e-4, eta 6 on the multi-ball
# tasks (2 otherwise). The bonus adds to the reward as the report does: unnormalised
# (intrinsic.normalize=false), so divided by the same return std as the reward
# (normalize_reward) and eta sets its weight against it, and mixed 1 : 1. (With the reward
# scaled and the bonus not, the bonus outweighed the balls: seed 0 went from the third ball
# to none by 110k steps while its coverage rose.)
ARM_ICM: dict[str, Any] = {
    "intrinsic": {"method": "icm", "ext_coef": 1.0, "int_coef": 1.0, "normalize": False,
                  "icm": {"encoder": "identity", "beta": 1.0, "eta": 6.0, "hidden": [200, 200],
                          "optimizer": "rmsprop", "lr": 3e-4, "epochs": 1, "num_minibatches": 40}},
}
# The report's multi-ball runs widen each ball's goal range 6 times (3.3)
_MULTIBALL = {"env": {"id": "arm:MultiBall", "num_envs": 5}, "arm": {"goal_range_scale": 6.0}}

# ViZDoom MyWayHome (the SGEM paper's, after Pathak et al. 2017): LSTM-A2C, the synchronous
# counterpart of their LSTM-A3C: the "universe" head (4 x 32 3x3 stride-2 convs, ELU, 288
# features on 42 x 42 frames) into an LSTM of 256, 20-step rollouts, entropy 0.01, gradient
# norm clipped at 40, gamma 0.99, n-step returns; 16 envs stand in for A3C's workers, in
# worker processes so that both cores step them, each pinned with its games to one core.
# RMSprop at 7e-4 (A2C's usual): one synchronous update per 320 steps makes 16 times fewer
# updates than 20 asynchronous workers at Pathak's Adam 1e-4, so their rate would learn far
# more slowly here.
_DOOM: dict[str, Any] = {
    "algo": "a2c",
    "total_steps": 2_000_000,
    "env": {"id": "vizdoom:MyWayHome-Sparse", "num_envs": 16, "vectorization": "worker"},
    # The envs in a worker process with their games' engines on one core (vizdoom.pin_cores),
    # the next rollout collected there while the learner trains on the other (a policy lag
    # of one update): 1.65x the speed of taking turns (docs/performance.md).
    "overlap": True,
    "vizdoom": {"pin_cores": True},
    "model": {"encoder": "universe", "hidden": [], "core": "lstm", "lstm_hidden": 256},
    "a2c": {"num_steps": 20, "lr": 7e-4, "optimizer": "rmsprop", "ent_coef": 0.01,
            "max_grad_norm": 40.0, "gamma": 0.99, "gae_lambda": 1.0},
    "eval": {"every_steps": 250_000, "episodes": 20, "num_envs": 4, "deterministic": False},
    "checkpoint_every_steps": 100_000,
}

#: the intrinsic section of each ViZDoom method (the study's rows)
DOOM_METHODS: dict[str, dict[str, Any]] = {
    "a2c": {},
    # Pathak et al.'s ViZDoom ICM: forward-loss weight beta 0.2, bonus eta 0.01 added to the
    # reward as it is (no normalising), the forward loss training the encoder as in their code,
    # one pass over each rollout. Their policy-loss weight lambda 0.1 and prediction scale 10
    # weigh the two losses under one Adam: ICM shares no parameters with the policy here and
    # has its own Adam, which a constant loss weight does not change, so what is kept of them
    # is the rate: the reference's 1e-4 times its scale 10, 1e-3.
    "icm": {"intrinsic": {"method": "icm", "normalize": False, "ext_coef": 1.0, "int_coef": 1.0,
                          "icm": {"eta": 0.01, "beta": 0.2, "lr": 1e-3, "hidden": [256],
                                  "epochs": 1, "num_minibatches": 1,
                                  "forward_trains_encoder": True}}},
    # Burda et al.'s RND as the spine has it (ext 2, int 1, bonus scaled by its running std).
    "rnd": {"intrinsic": {"method": "rnd"}},
    # SGEM with the paper's delta = 6 for ViZDoom; its bonus is scaled and mixed as RND's is,
    # since it predicts an RND target (the paper gives no scale; eta cancels in the scaling).
    "sgem": {"intrinsic": {"method": "sgem", "sgem": {"delta": 6}}},
    # Savinov et al.'s EC with its R-network pre-trained on random-policy steps, 6 % of the
    # budget (the paper's 0.6M of 10M), which count toward it (the paper shifts EC's curves
    # by them), then frozen.
    "ec": {"intrinsic": {"method": "ec", "ec": {"pretrain_fraction": 0.06, "online": False}}},
}

PRESETS: dict[str, dict[str, Any]] = {
    "cartpole-dqn": {
        "name": "cartpole-dqn", "algo": "dqn", "total_steps": 100_000,
        "env": {"id": "gym:CartPole-v1", "num_envs": 4},
        "model": {"encoder": "mlp", "hidden": [256, 256]},
        # Stable-Baselines3 zoo's CartPole settings (train_freq 256 -> one segment of 4 x 64
        # steps, 128 gradient steps, batch 64, [256, 256], eps 1 -> 0.04 over 16 % of the run;
        # its target_update_interval of 10 steps means a sync before every training phase,
        # as 256 does here), except two. The learning rate is the zoo's tuned DQN one for
        # Acrobot-v1 and LunarLander-v3, 6.3e-4: with the CartPole entry's 2.3e-3 (marked
        # "almost tuned") seed 0 never passed 341 in 100k steps and every seed's greedy return
        # swung between 20 and 500 from one evaluation to the next; with 6.3e-4 seeds 0 and 1
        # reach 500 by 60k. And double DQN (van Hasselt et al. 2016), where SB3's is vanilla.
        "dqn": {"num_steps": 64, "gradient_steps": 128, "lr": 6.3e-4, "batch_size": 64,
                "buffer_size": 100_000, "learning_starts": 1_000, "target_update_every": 256,
                "eps_start": 1.0, "eps_end": 0.04, "eps_fraction": 0.16, "gamma": 0.99,
                "double": True},
        "eval": _CARTPOLE_EVAL,
    },
    "cartpole-a2c": {
        "name": "cartpole-a2c", "algo": "a2c", "total_steps": 500_000,
        "env": {"id": "gym:CartPole-v1", "num_envs": 8},
        "model": {"encoder": "mlp", "hidden": [64, 64]},
        "a2c": {"num_steps": 20, "lr": 7e-4, "ent_coef": 0.01, "max_grad_norm": 40.0},
        "eval": _CARTPOLE_EVAL,
    },
    "mountaincar-ppo": {**_MOUNTAINCAR, "name": "mountaincar-ppo"},
    "mountaincar-icm": {
        **_MOUNTAINCAR, "name": "mountaincar-icm",
        # Pathak et al.'s ICM otherwise (lr 1e-3, beta 0.2, eta 1), sized down for a 2-D state;
        # the bonus is scaled by the running std of its discounted return (gamma 0.99) and
        # weighs as much as the extrinsic advantage.
        "intrinsic": {"method": "icm", "ext_coef": 1.0, "int_coef": 1.0,
                      "icm": {"hidden": [64, 64], "feature_dim": 32, "encoder_hidden": [64]}},
    },
    "arm-ppo": {**_ARM_PPO, "name": "arm-ppo"},
    "arm-ddpg": {**_ARM_DDPG, "name": "arm-ddpg"},
    "arm-multiball-ppo": {**_ARM_PPO, **_MULTIBALL, "name": "arm-multiball-ppo"},
    "arm-multiball-icm": {**_ARM_PPO, **_MULTIBALL, **ARM_ICM, "name": "arm-multiball-icm"},
    "arm-obstacles-icm": {**_ARM_PPO, **_MULTIBALL, **ARM_ICM, "name": "arm-obstacles-icm",
                          "env": {"id": "arm:MultiBallObstacles", "num_envs": 5}},
    "demo-icm": {},  # filled below: the demo's task and budget with ICM instead of RND
    "minigrid-ppo": {**_FAST, "name": "minigrid-ppo"},
    "minigrid-rnd": {
        **_FAST,
        "name": "minigrid-rnd",
        "intrinsic": {"method": "rnd", "ext_coef": 1.0, "int_coef": 0.5,
                      "rnd": {"hidden": [64, 64], "embed_dim": 64}},
    },
    "demo-ppo": {**_DEMO_COMMON, "name": "demo-ppo"},
    "demo-rnd": {
        **_DEMO_COMMON,
        "name": "demo-rnd",
        # int_coef 1.0 (Burda et al.'s): with 0.5, one training seed in three never found the
        # goal in 300k steps; with 1.0 seeds 0, 2 and 3 all solved it by 127k. The other
        # settings are those the demo was measured with: ext_coef 1, 64 warm-up steps, a
        # quarter of each batch for the predictor.
        "intrinsic": {"method": "rnd", "ext_coef": 1.0, "int_coef": 1.0, "warmup_steps": 64,
                      "rnd": {"update_proportion": 0.25}},
    },
}

#: the thesis's environments (its chapter 3) and budgets
THESIS_ENVS: dict[str, tuple[str, int, str]] = {
    "seqrooms": ("minigrid:MiniGrid-SequentialRooms-v0", 400_000, "4.1.1: sequential rooms"),
    "multiroom-n6": ("minigrid:MiniGrid-MultiRoom-N6-v0", 800_000, "4.1.2: MultiRoom-N6, seed 1"),
    "keycorridor-s5r3": ("minigrid:MiniGrid-KeyCorridorS5R3-v0", 800_000, "4.1.3: KeyCorridorS5R3, seed 1"),
    "double-spiral": ("minigrid:MiniGrid-DoubleSpiral-v0", 800_000, "4.2.1: double spiral, no reward"),
}
_THESIS_LABELS = {"random": "Random", "dqn": "DQN", "ppo": "PPO (Spinning Up)",
                  "rnd": "PPO + RND", "rnd-tuned": "PPO + RND, entropy 0.01 (explab)",
                  "rnd-spine": "PPO + RND, the spine's PPO"}
DESCRIPTIONS: dict[str, str] = {}
for _env, (_id, _steps, _what) in THESIS_ENVS.items():
    for _agent in THESIS_AGENTS:
        _name = f"thesis-{_env}-{_agent}"
        PRESETS[_name] = {**thesis_preset(_id, _agent, _steps), "name": _name}
        DESCRIPTIONS[_name] = f"thesis {_what}: {_THESIS_LABELS[_agent]}, {_steps // 1000}k steps"

PRESETS["demo-icm"] = {
    **_DEMO_COMMON, "name": "demo-icm",
    "intrinsic": {"method": "icm", "ext_coef": 1.0, "int_coef": 1.0},
}

for _key, _fragment in DOOM_METHODS.items():
    PRESETS[f"vizdoom-{_key}"] = {**copy.deepcopy(_DOOM), **copy.deepcopy(_fragment), "name": f"vizdoom-{_key}"}

DESCRIPTIONS = {**DESCRIPTIONS,
    "cartpole-dqn": "double DQN on gym:CartPole-v1 (Stable-Baselines3 zoo settings, lr 6.3e-4), 100k steps",
    "cartpole-a2c": "A2C (20-step rollouts, entropy 0.01, clip 40) on gym:CartPole-v1, 500k steps",
    "mountaincar-ppo": "Gaussian PPO on gym:MountainCarContinuous-v0, 300k steps",
    "mountaincar-icm": "Gaussian PPO + ICM on gym:MountainCarContinuous-v0, same budget",
    "arm-ppo": "arm report, Fig. 4: Gaussian PPO (Table 1) on arm:Reach, dense reward, 600k steps",
    "arm-ddpg": "arm report, Fig. 4: DDPG (Table 1) on arm:Reach, dense reward, 600k steps",
    "arm-multiball-ppo": "arm report, Fig. 5: PPO on arm:MultiBall, sparse, goal ranges 6x wider",
    "arm-multiball-icm": "arm report, Fig. 5: ICM-PPO (state features, beta 1, eta 6) on arm:MultiBall",
    "arm-obstacles-icm": "arm report, Fig. 6: ICM-PPO on arm:MultiBallObstacles (collisions penalised)",
    "demo-icm": "PPO + ICM on the demo's task and budget (MultiRoom-N4-S5, layout seed 1)",
    "minigrid-ppo": "the fast default: PPO on envpool's C++ MiniGrid (DoorKey-6x6), 32 envs, MLP",
    "minigrid-rnd": "the fast default with RND: PPO + RND on envpool's C++ MiniGrid, 32 envs",
    "demo-ppo": "plain PPO on MultiRoom-N4-S5 (layout seed 1), symbolic view: the demo's baseline",
    "demo-rnd": "PPO + RND on the same task and budget: the demo",
    "vizdoom-a2c": "LSTM-A2C on vizdoom:MyWayHome-Sparse (set env.id for Dense or VerySparse)",
    "vizdoom-icm": "LSTM-A2C + ICM, Pathak et al.'s ViZDoom settings, on MyWayHome-Sparse",
    "vizdoom-rnd": "LSTM-A2C + RND on MyWayHome-Sparse",
    "vizdoom-sgem": "LSTM-A2C + SGEM (delta 6) on MyWayHome-Sparse",
    "vizdoom-ec": "LSTM-A2C + Episodic Curiosity (R-network pre-trained on 6 % of the steps, 0.6M of 10M) on MyWayHome-Sparse",
}


def get_preset(name: str) -> dict[str, Any]:
    if name not in PRESETS:
        from explab.envs.suite import looks_like_env_id
        from explab.registry import did_you_mean

        hint = "Run `explab list presets`, or pass a YAML file"
        if looks_like_env_id(name):  # `explab train gym:CartPole-v1`
            hint = (f"'{name}' looks like an env id: pass it as env.id={name} (`explab train "
                    f"env.id={name}`); `explab list presets` lists the presets")
        raise ConfigError(did_you_mean("preset", name, PRESETS, hint, n=3, show_choices=False))
    return copy.deepcopy(PRESETS[name])


# ------------------------------------------------- lab3d: DeepMind Lab's levels (issue 28)
# Explore Goal Locations and Stairway to Melon rebuilt on ViZDoom (the lab3d: suite), with
# the ViZDoom methods as they are (the same LSTM-A2C, its 16 split envs pinned to the cores,
# and DOOM_METHODS' bonus fragments), except two the paper sets for DeepMind Lab: SGEM looks
# delta = 3 steps ahead (6 on ViZDoom), and EC pre-trains on 0.6M of Figure 6's 1.7M steps
# (a fraction, so a smaller budget pre-trains on as large a share). SGEM is the one issue 26
# fixed (RND's whitened target, the expected error under q), as the vizdoom study runs it.
LAB3D_EC_PRETRAIN = 0.6 / 1.7
_LAB3D: dict[str, Any] = {k: copy.deepcopy(v) for k, v in _DOOM.items() if k != "vizdoom"}
_LAB3D["env"]["id"] = "lab3d:ExploreGoalLocations-Small"
_LAB3D["lab3d"] = {"pin_cores": True}
_LAB3D["total_steps"] = 1_700_000
LAB3D_METHODS: dict[str, dict[str, Any]] = copy.deepcopy(DOOM_METHODS)
LAB3D_METHODS["sgem"]["intrinsic"]["sgem"]["delta"] = 3
LAB3D_METHODS["ec"]["intrinsic"]["ec"]["pretrain_fraction"] = LAB3D_EC_PRETRAIN
for _key, _fragment in LAB3D_METHODS.items():
    PRESETS[f"lab3d-{_key}"] = {**copy.deepcopy(_LAB3D), **copy.deepcopy(_fragment), "name": f"lab3d-{_key}"}
DESCRIPTIONS.update({
    "lab3d-a2c": "LSTM-A2C on lab3d:ExploreGoalLocations-Small, 1.7M steps (env.id=lab3d:StairwayToMelon for the other)",
    "lab3d-icm": "LSTM-A2C + ICM (the ViZDoom settings) on lab3d:ExploreGoalLocations-Small",
    "lab3d-rnd": "LSTM-A2C + RND on lab3d:ExploreGoalLocations-Small",
    "lab3d-sgem": "LSTM-A2C + SGEM (delta 3, the paper's for DeepMind Lab) on lab3d:ExploreGoalLocations-Small",
    "lab3d-ec": "LSTM-A2C + Episodic Curiosity (R-network pre-trained on 0.6M of 1.7M steps) on lab3d:ExploreGoalLocations-Small",
})
