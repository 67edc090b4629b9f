"""MountainCarContinuous (``mountaincar``): Gaussian PPO against PPO + ICM over seeds 0-3, the
same budget, on the ``mountaincar-*`` presets; explab's own comparison, no paper's."""

from __future__ import annotations

from explab.experiments.presets import PRESETS, study_fragment
from explab.study.model import Figure, Group, Method, Milestone, Study, register_study

#: the eval return that counts as having reached the flag
FLAG = 90.0


@register_study
def study_mountaincar() -> Study:
    """The ``mountaincar-ppo`` and ``mountaincar-icm`` presets as they are, one run per seed
    (what ``benchmarks/mountaincar_sweep.py`` ran by hand before it became this study)."""
    base = study_fragment("mountaincar-ppo")
    steps = int(base["total_steps"])
    return Study(
        name="mountaincar", title="MountainCarContinuous: Gaussian PPO with and without ICM",
        paper="explab's own comparison (docs/results.md)",
        base=base,
        groups=(Group("mountaincar", "MountainCarContinuous", PRESETS["mountaincar-ppo"]["env"]["id"]),),
        methods=(Method("ppo", "PPO", {}), Method("icm", "PPO + ICM", study_fragment("mountaincar-icm"))),
        budgets={"reduced": steps, "full": steps},
        seeds=(0, 1, 2, 3),
        metric="return",
        figures=(Figure("eval_return", "Evaluation return", ("mountaincar",), ("ppo", "icm")),
                 Figure("eval_success", "Evaluation success rate", ("mountaincar",), ("ppo", "icm"),
                        column="eval/success", ylabel="success rate (evaluation)")),
        milestones=(Milestone(f"First evaluation return ≥ {FLAG:g}", "eval/return", FLAG),),
        final_columns=(("eval/return", "final return"), ("eval/success", "final success")),
        per_run_maps=("mountaincar",),
        notes=(("Both presets: 8 envs × 256 steps, 10 epochs × 8 minibatches, lr 3e-4, no entropy "
               "bonus, starting std 1 (CleanRL's `ppo_continuous_action` settings), observations "
               "scaled to [-1, 1] by their bounds (`gym.scale_obs=true`). ICM: lr 1e-3, β 0.2, η 1, "
               "[64, 64] heads, 32 features; `ext_coef` 1, `int_coef` 1. Evaluation every 20k "
               "steps, 10 deterministic episodes."),),
    )
