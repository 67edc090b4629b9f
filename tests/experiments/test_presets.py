"""The presets' registry (explab.experiments.presets) over its family modules: each preset is
one family's, the registry holds every one, and each family's names say which family it is."""

from __future__ import annotations

from explab.experiments import presets
from explab.experiments.presets import DESCRIPTIONS, FAMILIES, PRESETS

#: the names each family module holds
PREFIXES = {"demo": ("demo-",), "fast": ("minigrid-",), "thesis": ("thesis-",),
            "classic": ("cartpole-", "mountaincar-"), "arm": ("arm-",), "vizdoom": ("vizdoom-",),
            "lab3d": ("lab3d-",)}


def test_every_preset_is_one_familys_and_in_the_registry() -> None:
    names = [name for family in FAMILIES for name in family.PRESETS]
    assert len(names) == len(set(names)), "two families name the same preset"
    assert set(names) == set(PRESETS) == set(DESCRIPTIONS)
    for family in FAMILIES:
        short = family.__name__.rpartition(".")[2]
        assert set(family.DESCRIPTIONS) == set(family.PRESETS), short
        for name, preset in family.PRESETS.items():
            assert PRESETS[name] is preset and DESCRIPTIONS[name] == family.DESCRIPTIONS[name]
            assert name.startswith(PREFIXES[short]), f"{name} is not a {short} preset"
    assert {f.__name__.rpartition(".")[2] for f in FAMILIES} == set(PREFIXES)


def test_the_registry_keeps_the_names_imported_from_it() -> None:
    """What code and docs import from ``explab.experiments.presets`` stays importable there."""
    for name in ("PRESETS", "DESCRIPTIONS", "get_preset", "study_fragment", "DOOM_METHODS",
                 "LAB3D_METHODS", "THESIS_AGENTS", "_THESIS_ENV", "_THESIS_LABELS"):
        assert hasattr(presets, name), name
