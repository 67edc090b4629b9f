"""The ViZDoom presets (``vizdoom-*``): LSTM-A2C on MyWayHome alone and with each bonus
(``DOOM_METHODS``, the ``vizdoom`` study's rows), Pathak et al.'s settings."""

from __future__ import annotations

import copy
from typing import Any

# ViZDoom MyWayHome (the SGEM paper's, after Pathak et al. 2017): LSTM-A2C, the synchronous
# counterpart of their LSTM-A3C: the "universe" head (4 x 32 3x3 stride-2 convs, ELU, 288
# features on 42 x 42 frames) into an LSTM of 256, 20-step rollouts, entropy 0.01, gradient
# norm clipped at 40, gamma 0.99, n-step returns; 16 envs stand in for A3C's workers, in
# worker processes so that both cores step them, each pinned with its games to one core.
# RMSprop at 7e-4 (A2C's usual): one synchronous update per 320 steps makes 16 times fewer
# updates than 20 asynchronous workers at Pathak's Adam 1e-4, so their rate would learn far
# more slowly here. The lab3d presets share it, on their own suite.
DOOM_BASE: dict[str, Any] = {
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


def method_presets(family: str, base: dict[str, Any],
                   methods: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """``<family>-<method>``: ``base`` with each method's fragment over it (its top-level
    keys replaced), as the vizdoom and lab3d presets are made."""
    return {f"{family}-{key}": {**copy.deepcopy(base), **copy.deepcopy(fragment),
                                "name": f"{family}-{key}"}
            for key, fragment in methods.items()}


PRESETS: dict[str, dict[str, Any]] = method_presets("vizdoom", DOOM_BASE, DOOM_METHODS)

DESCRIPTIONS: dict[str, str] = {
    "vizdoom-a2c": "LSTM-A2C on vizdoom:MyWayHome-Sparse (set env.id for Dense or VerySparse)",
    "vizdoom-icm": "LSTM-A2C + ICM, Pathak et al.'s ViZDoom settings, on MyWayHome-Sparse",
    "vizdoom-rnd": "LSTM-A2C + RND on MyWayHome-Sparse",
    "vizdoom-sgem": "LSTM-A2C + SGEM (delta 6) on MyWayHome-Sparse",
    "vizdoom-ec": "LSTM-A2C + Episodic Curiosity (R-network pre-trained on 6 % of the steps, 0.6M of 10M) on MyWayHome-Sparse",
}
