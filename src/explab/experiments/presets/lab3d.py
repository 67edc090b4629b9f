"""The lab3d presets (``lab3d-*``): DeepMind Lab's levels rebuilt on ViZDoom (issue 28), with
the ViZDoom methods (``LAB3D_METHODS``), which the ``lab3d-*`` studies run."""

from __future__ import annotations

import copy
from typing import Any

from explab.experiments.presets.vizdoom import DOOM_BASE, DOOM_METHODS, method_presets

# Explore Goal Locations and Stairway to Melon rebuilt on ViZDoom (the lab3d: suite), with
# the ViZDoom methods as they are (the same LSTM-A2C, its 16 split envs pinned to the cores,
# and DOOM_METHODS' bonus fragments), except two the paper sets for DeepMind Lab: SGEM looks
# delta = 3 steps ahead (6 on ViZDoom), and EC pre-trains on 0.6M of Figure 6's 1.7M steps
# (a fraction, so a smaller budget pre-trains on as large a share). SGEM is the one issue 26
# fixed (RND's whitened target, the expected error under q), as the vizdoom study runs it.
LAB3D_EC_PRETRAIN = 0.6 / 1.7
_LAB3D: dict[str, Any] = {k: copy.deepcopy(v) for k, v in DOOM_BASE.items() if k != "vizdoom"}
_LAB3D["env"]["id"] = "lab3d:ExploreGoalLocations-Small"
_LAB3D["lab3d"] = {"pin_cores": True}
_LAB3D["total_steps"] = 1_700_000
LAB3D_METHODS: dict[str, dict[str, Any]] = copy.deepcopy(DOOM_METHODS)
LAB3D_METHODS["sgem"]["intrinsic"]["sgem"]["delta"] = 3
LAB3D_METHODS["ec"]["intrinsic"]["ec"]["pretrain_fraction"] = LAB3D_EC_PRETRAIN

DESCRIPTIONS: dict[str, str] = {
    "lab3d-a2c": "LSTM-A2C on lab3d:ExploreGoalLocations-Small, 1.7M steps (env.id=lab3d:StairwayToMelon for the other)",
    "lab3d-icm": "LSTM-A2C + ICM (the ViZDoom settings) on lab3d:ExploreGoalLocations-Small",
    "lab3d-rnd": "LSTM-A2C + RND on lab3d:ExploreGoalLocations-Small",
    "lab3d-sgem": "LSTM-A2C + SGEM (delta 3, the paper's for DeepMind Lab) on lab3d:ExploreGoalLocations-Small",
    "lab3d-ec": "LSTM-A2C + Episodic Curiosity (R-network pre-trained on 0.6M of 1.7M steps) on lab3d:ExploreGoalLocations-Small",
}

PRESETS: dict[str, dict[str, Any]] = method_presets("lab3d", _LAB3D, LAB3D_METHODS)
