"""Classic control (``cartpole-*``, ``mountaincar-*``): the second suite and the other
learners, each on a task it is known to solve; the ``mountaincar`` study runs PPO against
PPO + ICM."""

from __future__ import annotations

from typing import Any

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
# did not change that in seeds 0 and 1). The `mountaincar` study runs both.
_MOUNTAINCAR: dict[str, Any] = {
    "total_steps": 300_000,
    "env": {"id": "gym:MountainCarContinuous-v0", "num_envs": 8},
    "gym": {"scale_obs": True},
    "model": {"encoder": "mlp", "hidden": [64, 64], "log_std_init": 0.0},
    "ppo": {"num_steps": 256, "lr": 3e-4, "gamma": 0.99, "gae_lambda": 0.95, "epochs": 10,
            "num_minibatches": 8, "ent_coef": 0.0, "max_grad_norm": 0.5},
    "eval": {"every_steps": 20_000, "episodes": 10, "num_envs": 10, "deterministic": True},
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
}

DESCRIPTIONS: dict[str, str] = {
    "cartpole-dqn": "double DQN on gym:CartPole-v1 (Stable-Baselines3 zoo settings, lr 6.3e-4), 100k steps",
    "cartpole-a2c": "A2C (20-step rollouts, entropy 0.01, clip 40) on gym:CartPole-v1, 500k steps",
    "mountaincar-ppo": "Gaussian PPO on gym:MountainCarContinuous-v0, 300k steps",
    "mountaincar-icm": "Gaussian PPO + ICM on gym:MountainCarContinuous-v0, same budget",
}
