"""The studies explab ships: each document's table and figures as a sweep (see
:mod:`explab.experiments.study`). ``explab sweep NAME`` runs one, ``explab report NAME``
writes its results page."""

from __future__ import annotations

import copy

from explab.experiments.presets import DOOM_METHODS, PRESETS
from explab.experiments.study import Figure, Group, Method, Study, register_study

_DOOM_LABELS = {"a2c": "LSTM-A2C", "icm": "ICM", "ec": "EC", "rnd": "RND", "sgem": "SGEM"}


def _doom_base() -> dict:
    base = copy.deepcopy(PRESETS["vizdoom-a2c"])
    base.pop("name")
    return base


@register_study
def study_vizdoom() -> Study:
    """Seed 000's Table 1 and Figures 5 and 8: ViZDoom MyWayHome with reward dense, sparse and
    very sparse, LSTM-A2C alone and with ICM, EC, RND and SGEM; and SGEM's delta = 6 against
    delta = 1 on very sparse."""
    fragments = copy.deepcopy(DOOM_METHODS)
    # EC's pre-training keeps the paper's share of the budget (0.6M of 10M) at the reduced
    # budget, where the full 0.6M would leave it 40 % of its steps.
    fragments["ec"]["intrinsic"]["ec"]["pretrain_steps"] = 60_000
    methods = tuple(Method(k, _DOOM_LABELS[k], fragments[k])
                    for k in ("a2c", "icm", "ec", "rnd", "sgem") if k in fragments)
    extra: tuple[tuple[str, Method], ...] = ()
    if "sgem" in DOOM_METHODS:
        d1 = copy.deepcopy(DOOM_METHODS["sgem"])
        d1["intrinsic"]["sgem"] = {**d1["intrinsic"].get("sgem", {}), "delta": 1}
        extra = (("very_sparse", Method("sgem-delta1", "SGEM (δ = 1)", d1)),)
    paper = {"a2c": (1.0, 0.0, 0.0), "icm": (1.0, 0.667, 0.686), "ec": (1.0, 1.0, 0.755),
             "rnd": (1.0, 1.0, 1.0), "sgem": (1.0, 1.0, 1.0)}
    groups = (Group("dense", "dense", "vizdoom:MyWayHome-Dense"),
              Group("sparse", "sparse", "vizdoom:MyWayHome-Sparse"),
              Group("very_sparse", "very sparse", "vizdoom:MyWayHome-VerySparse"))
    return Study(
        name="vizdoom",
        title="ViZDoom MyWayHome: success ratio with dense, sparse and very sparse reward",
        paper="seed 000 (SGEM), Table 1 and Figures 5 and 8",
        base=_doom_base(),
        groups=groups,
        methods=methods,
        extra=extra,
        budgets={"reduced": 1_000_000, "full": 10_000_000},
        figures=(
            Figure("fig5", "Figure 5: success ratio during training",
                   ("dense", "sparse", "very_sparse"), tuple(m.key for m in methods)),
            Figure("fig8", "Figure 8: SGEM's multi-step prediction, δ = 6 against δ = 1 (very sparse)",
                   ("very_sparse",), ("sgem", "sgem-delta1")),
        ),
        anchors={(g.key, m): v for m, vals in paper.items() for g, v in zip(groups, vals)},
        speedups={("sgem", "icm"): 3.1, ("sgem", "rnd"): 2.0},
        heatmap_group="very_sparse",
        notes=(
            ("Pathak et al. (2017), ICM + A3C: 100 % success on sparse; on very sparse a perfect "
            "score in 66 % of runs. Plain A3C never succeeds on sparse or very sparse."),
            ("The paper trains each method for 10M steps (6 runs each) with LSTM-A3C; EC's curves "
            "are shifted by its 0.6M pre-training frames. Its success ratio at 10M steps is "
            "the table's 'paper' column."),
            ("Here EC pre-trains its R-network on 60k random-policy steps, the paper's 6 % of "
             "the budget at the reduced one, counted in its steps; the others train from step 0."),
            ("Ours: LSTM-A2C (16 envs × 20-step rollouts, RMSprop 7e-4) in place of LSTM-A3C, "
             "two seeds a cell; see the vizdoom-* presets for every setting."),
        ),
    )
