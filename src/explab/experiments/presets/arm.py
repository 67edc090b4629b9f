"""The arm report's presets (``arm-*``, its Table 1): PPO and DDPG on explab's 7-DOF arm
(the ``arm:`` suite), and ICM-PPO on its multi-ball tasks, which the ``arm`` study runs."""

from __future__ import annotations

from typing import Any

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

PRESETS: dict[str, dict[str, Any]] = {
    "arm-ppo": {**_ARM_PPO, "name": "arm-ppo"},
    "arm-ddpg": {**_ARM_DDPG, "name": "arm-ddpg"},
    "arm-multiball-ppo": {**_ARM_PPO, **_MULTIBALL, "name": "arm-multiball-ppo"},
    "arm-multiball-icm": {**_ARM_PPO, **_MULTIBALL, **ARM_ICM, "name": "arm-multiball-icm"},
    "arm-obstacles-icm": {**_ARM_PPO, **_MULTIBALL, **ARM_ICM, "name": "arm-obstacles-icm",
                          "env": {"id": "arm:MultiBallObstacles", "num_envs": 5}},
}

DESCRIPTIONS: dict[str, str] = {
    "arm-ppo": "arm report, Fig. 4: Gaussian PPO (Table 1) on arm:Reach, dense reward, 600k steps",
    "arm-ddpg": "arm report, Fig. 4: DDPG (Table 1) on arm:Reach, dense reward, 600k steps",
    "arm-multiball-ppo": "arm report, Fig. 5: PPO on arm:MultiBall, sparse, goal ranges 6x wider",
    "arm-multiball-icm": "arm report, Fig. 5: ICM-PPO (state features, beta 1, eta 6) on arm:MultiBall",
    "arm-obstacles-icm": "arm report, Fig. 6: ICM-PPO on arm:MultiBallObstacles (collisions penalised)",
}
