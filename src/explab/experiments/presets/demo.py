"""The demo's presets (``demo-*``): PPO with and without RND on MultiRoom-N4-S5 with the
symbolic view, the pair ``explab demo`` trains side by side, and ICM on the same task."""

from __future__ import annotations

from typing import Any

_DEMO_ENV = "minigrid:MiniGrid-MultiRoom-N4-S5-v1"

_DEMO_COMMON: dict[str, Any] = {
    "total_steps": 300_000,
    "env": {"id": _DEMO_ENV, "num_envs": 16},
    "minigrid": {"obs": "symbolic", "layout_seed": 1},
    "ppo": {"num_steps": 128, "lr": 5e-4, "ent_coef": 0.01, "num_minibatches": 4, "epochs": 4},
    "eval": {"every_steps": 25_000, "episodes": 50, "num_envs": 10},
}

PRESETS: dict[str, dict[str, Any]] = {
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
    # the demo's task and budget with ICM instead of RND
    "demo-icm": {
        **_DEMO_COMMON, "name": "demo-icm",
        "intrinsic": {"method": "icm", "ext_coef": 1.0, "int_coef": 1.0},
    },
}

DESCRIPTIONS: dict[str, str] = {
    "demo-icm": "PPO + ICM on the demo's task and budget (MultiRoom-N4-S5, layout seed 1)",
    "demo-ppo": "plain PPO on MultiRoom-N4-S5 (layout seed 1), symbolic view: the demo's baseline",
    "demo-rnd": "PPO + RND on the same task and budget: the demo",
}
