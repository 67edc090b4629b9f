"""Named configs. A preset is a partial config dict; anything it leaves out keeps its default.

The ``thesis-*`` presets follow the RND thesis (seed 001, Appendix A): RGB partial views
through its CNN (32/64 channels, kernels 8/4, strides 4/2), [64, 64] hidden layers, gamma
0.99, lambda 0.95, clip 0.2, intrinsic weight 0.2 against 0.8 extrinsic, predictor learning
rate 1e-4, layout seed 1, 800k steps, evaluation every 20k steps over 50 episodes.
"""

from __future__ import annotations

import copy
import difflib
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


def _thesis(env_id: str, rnd: bool, steps: int = 800_000) -> dict[str, Any]:
    preset: dict[str, Any] = {
        "total_steps": steps,
        "env": {"id": env_id, "num_envs": 8},
        "minigrid": {"obs": "rgb", "layout_seed": 1},
        "model": {"encoder": "pixel_cnn", "hidden": [64, 64]},
        "ppo": {"gamma": 0.99, "gae_lambda": 0.95, "clip_coef": 0.2, "lr": 3e-4},
        "eval": {"every_steps": 20_000, "episodes": 50},
    }
    if rnd:
        preset["intrinsic"] = {"method": "rnd", "ext_coef": 0.8, "int_coef": 0.2,
                               "rnd": {"lr": 1e-4, "hidden": [64, 64]}}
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

PRESETS: dict[str, dict[str, Any]] = {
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
    "thesis-multiroom-n6-ppo": {**_thesis("minigrid:MiniGrid-MultiRoom-N6-v0", False), "name": "thesis-multiroom-n6-ppo"},
    "thesis-multiroom-n6-rnd": {**_thesis("minigrid:MiniGrid-MultiRoom-N6-v0", True), "name": "thesis-multiroom-n6-rnd"},
    "thesis-keycorridor-s5r3-ppo": {**_thesis("minigrid:MiniGrid-KeyCorridorS5R3-v0", False), "name": "thesis-keycorridor-s5r3-ppo"},
    "thesis-keycorridor-s5r3-rnd": {**_thesis("minigrid:MiniGrid-KeyCorridorS5R3-v0", True), "name": "thesis-keycorridor-s5r3-rnd"},
}

DESCRIPTIONS = {
    "minigrid-ppo": "the fast default: PPO on envpool's C++ MiniGrid (DoorKey-6x6), 32 envs, MLP",
    "minigrid-rnd": "the fast default with RND: PPO + RND on envpool's C++ MiniGrid, 32 envs",
    "demo-ppo": "plain PPO on MultiRoom-N4-S5 (layout seed 1), symbolic view: the demo's baseline",
    "demo-rnd": "PPO + RND on the same task and budget: the demo",
    "thesis-multiroom-n6-ppo": "thesis 4.1.2: MultiRoom-N6, seed 1, RGB view, PPO",
    "thesis-multiroom-n6-rnd": "thesis 4.1.2: MultiRoom-N6, seed 1, RGB view, PPO + RND",
    "thesis-keycorridor-s5r3-ppo": "thesis 4.1.3: KeyCorridorS5R3, seed 1, RGB view, PPO",
    "thesis-keycorridor-s5r3-rnd": "thesis 4.1.3: KeyCorridorS5R3, seed 1, RGB view, PPO + RND",
}


def get_preset(name: str) -> dict[str, Any]:
    if name not in PRESETS:
        close = difflib.get_close_matches(name, PRESETS, n=3)
        hint = f" Did you mean {', '.join(close)}?" if close else ""
        raise ConfigError(
            f"unknown preset '{name}'.{hint} Run `explab list presets`, or pass a YAML file"
        )
    return copy.deepcopy(PRESETS[name])
