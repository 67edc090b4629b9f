"""The RND thesis's presets (``thesis-<env>-<agent>``): its agents (``THESIS_AGENTS``) on its
environments (``THESIS_ENVS``), which the ``rnd-*`` studies run.

They follow the RND thesis (Walsh, University of Bath, 2024, Appendix A): RGB partial views
through its CNN (32/64 channels, kernels 8/4, strides 4/2), [64, 64] hidden layers, gamma
0.99, lambda 0.95, clip 0.2, intrinsic weight 0.2 against 0.8 extrinsic, predictor learning
rate 1e-4, layout seed 1, 800k steps, evaluation every 20k steps over 50 episodes.
"""

from __future__ import annotations

import copy
from typing import Any

from explab.config import deep_merge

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
    preset = deep_merge(copy.deepcopy(_THESIS_ENV), copy.deepcopy(THESIS_AGENTS[agent]))
    preset["total_steps"] = steps
    preset.setdefault("env", {})["id"] = env_id
    return preset


#: the thesis's environments (its chapter 3) and budgets
THESIS_ENVS: dict[str, tuple[str, int, str]] = {
    "seqrooms": ("minigrid:MiniGrid-SequentialRooms-v0", 400_000, "4.1.1: sequential rooms"),
    "multiroom-n6": ("minigrid:MiniGrid-MultiRoom-N6-v0", 800_000, "4.1.2: MultiRoom-N6, seed 1"),
    "keycorridor-s5r3": ("minigrid:MiniGrid-KeyCorridorS5R3-v0", 800_000, "4.1.3: KeyCorridorS5R3, seed 1"),
    "double-spiral": ("minigrid:MiniGrid-DoubleSpiral-v0", 800_000, "4.2.1: double spiral, no reward"),
}
#: each agent as the list and the pages name it
_THESIS_LABELS = {"random": "Random", "dqn": "DQN", "ppo": "PPO (Spinning Up)",
                  "rnd": "PPO + RND", "rnd-tuned": "PPO + RND, entropy 0.01 (explab)",
                  "rnd-spine": "PPO + RND, the spine's PPO"}

PRESETS: dict[str, dict[str, Any]] = {}
DESCRIPTIONS: dict[str, str] = {}
for _env, (_id, _steps, _what) in THESIS_ENVS.items():
    for _agent in THESIS_AGENTS:
        _name = f"thesis-{_env}-{_agent}"
        PRESETS[_name] = {**thesis_preset(_id, _agent, _steps), "name": _name}
        DESCRIPTIONS[_name] = f"thesis {_what}: {_THESIS_LABELS[_agent]}, {_steps // 1000}k steps"
