"""The fast defaults (``minigrid-ppo``, ``minigrid-rnd``): the quickest way to train on a
built-in MiniGrid id."""

from __future__ import annotations

from typing import Any

# envpool's C++ envs, the symbolic view, a flat MLP and a small RND (the thesis's [64, 64]
# layers). The layout changes every episode on this backend, as envpool draws it from each
# env's own random stream.
_FAST: dict[str, Any] = {
    "total_steps": 2_000_000,
    "env": {"id": "minigrid:MiniGrid-DoorKey-6x6-v0", "num_envs": 32},
    "minigrid": {"backend": "envpool", "obs": "symbolic", "layout_seed": None},
    "model": {"encoder": "mlp", "hidden": [64, 64]},
    "ppo": {"num_steps": 128, "lr": 5e-4, "num_minibatches": 4, "epochs": 4},
    "eval": {"every_steps": 100_000, "episodes": 50, "num_envs": 10},
}

PRESETS: dict[str, dict[str, Any]] = {
    "minigrid-ppo": {**_FAST, "name": "minigrid-ppo"},
    "minigrid-rnd": {
        **_FAST,
        "name": "minigrid-rnd",
        "intrinsic": {"method": "rnd", "ext_coef": 1.0, "int_coef": 0.5,
                      "rnd": {"hidden": [64, 64], "embed_dim": 64}},
    },
}

DESCRIPTIONS: dict[str, str] = {
    "minigrid-ppo": "the fast default: PPO on envpool's C++ MiniGrid (DoorKey-6x6), 32 envs, MLP",
    "minigrid-rnd": "the fast default with RND: PPO + RND on envpool's C++ MiniGrid, 32 envs",
}
