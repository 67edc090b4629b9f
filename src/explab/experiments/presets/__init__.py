"""Named configs. A preset is a partial config dict; anything it leaves out keeps its default.

Each family's presets are a module of their own, beside the studies that run them
(:mod:`explab.experiments.studies`): :mod:`~.demo` (``demo-*``), :mod:`~.fast`
(``minigrid-ppo``, ``minigrid-rnd``), :mod:`~.thesis` (``thesis-*``), :mod:`~.classic`
(``cartpole-*``, ``mountaincar-*``), :mod:`~.arm` (``arm-*``), :mod:`~.vizdoom`
(``vizdoom-*``) and :mod:`~.lab3d` (``lab3d-*``); each holds its ``PRESETS`` and their one-line
``DESCRIPTIONS``. This is the registry that gathers them: :func:`get_preset` (with one "did
you mean" error), :func:`study_fragment`, and the names other modules import from here.
"""

from __future__ import annotations

import copy
from typing import Any

from explab.errors import ConfigError
from explab.experiments.presets import arm, classic, demo, fast, lab3d, thesis, vizdoom
from explab.experiments.presets.arm import ARM_ICM
from explab.experiments.presets.lab3d import LAB3D_EC_PRETRAIN, LAB3D_METHODS
from explab.experiments.presets.thesis import (
    _THESIS_ENV,
    _THESIS_LABELS,
    THESIS_AGENTS,
    THESIS_ENVS,
    THESIS_EVAL,
    thesis_preset,
)
from explab.experiments.presets.vizdoom import DOOM_METHODS
from explab.registry import did_you_mean

# the names imported from here (the family modules hold them)
__all__ = [
    "ARM_ICM", "DESCRIPTIONS", "DOOM_METHODS", "FAMILIES", "LAB3D_EC_PRETRAIN", "LAB3D_METHODS",
    "PRESETS", "THESIS_AGENTS", "THESIS_ENVS", "THESIS_EVAL", "_THESIS_ENV", "_THESIS_LABELS",
    "get_preset", "study_fragment", "thesis_preset",
]

#: the preset families (tests/experiments/test_presets.py: each name is one family's)
FAMILIES = (thesis, classic, arm, demo, fast, vizdoom, lab3d)
_FAMILY = {name: family for family in FAMILIES for name in family.PRESETS}
# The order `explab list presets` prints them in, as it always has: family by family, but for
# the demo's ICM variant, listed before the fast defaults and the demo's own pair.
_ORDER = dict.fromkeys([*thesis.PRESETS, *classic.PRESETS, *arm.PRESETS, "demo-icm", *fast.PRESETS,
                        *demo.PRESETS, *vizdoom.PRESETS, *lab3d.PRESETS])

#: every preset by name, in the listing's order
PRESETS: dict[str, dict[str, Any]] = {name: _FAMILY[name].PRESETS[name] for name in _ORDER}
#: each preset's line in `explab list presets`
DESCRIPTIONS: dict[str, str] = {name: _FAMILY[name].DESCRIPTIONS[name] for name in _ORDER}


def get_preset(name: str) -> dict[str, Any]:
    """A copy of preset ``name`` (a caller may change it); an unknown name is one error with the
    closest names, or says to pass an env id as ``env.id=``."""
    if name not in PRESETS:
        from explab.envs.suite import looks_like_env_id

        hint = "Run `explab list presets`, or pass a YAML file"
        if looks_like_env_id(name):  # `explab train gym:CartPole-v1`
            hint = (f"'{name}' looks like an env id: pass it as env.id={name} (`explab train "
                    f"env.id={name}`); `explab list presets` lists the presets")
        raise ConfigError(did_you_mean("preset", name, PRESETS, hint, n=3, show_choices=False))
    return copy.deepcopy(PRESETS[name])


def study_fragment(name: str) -> dict[str, Any]:
    """Preset ``name`` as a study's method (or base): its settings without its name and env id,
    which the study's cell and group give."""
    cfg = copy.deepcopy(PRESETS[name])
    cfg.pop("name")
    cfg.get("env", {}).pop("id", None)  # the group's
    return cfg

