"""The arm report's study (``arm``): DDPG against PPO on a 7-DOF arm, then ICM-PPO with
sparse multi-ball rewards and obstacles, on the ``arm-*`` presets."""

from __future__ import annotations

from explab.experiments.presets import study_fragment
from explab.study.model import Figure, Group, Method, Milestone, Study, register_study


@register_study
def study_arm() -> Study:
    """Seed 002's Figures 4-6 on explab's 7-DOF arm: DDPG against PPO with the dense reward
    (Reach), PPO against ICM-PPO with three balls and sparse rewards (MultiBall, goal ranges
    6 times wider), ICM-PPO with obstacles (MultiBallObstacles)."""
    base = study_fragment("arm-ppo")
    ddpg = study_fragment("arm-ddpg")
    ddpg.update({"normalize_reward": False, "model": {"separate_critic": False}})  # PPO's, in the base
    multi = {"arm": {"goal_range_scale": 6.0}}
    icm = {**study_fragment("arm-multiball-icm")}
    return Study(
        name="arm", title="7-DOF arm: DDPG against PPO, then ICM-PPO with sparse multi-ball rewards and obstacles",
        paper="the arm report (*Enhancing Exploration through Deep Learning in SL Environment*: ICM with PPO on a 7-DOF arm), Figures 4–6 and Table 1",
        base=base,
        groups=(Group("reach", "Reach (dense reward)", "arm:Reach"),
                Group("multiball", "MultiBall (sparse, 3 balls)", "arm:MultiBall"),
                Group("obstacles", "MultiBallObstacles (3 balls, 3 obstacles)", "arm:MultiBallObstacles")),
        methods=(),
        extra=(("reach", Method("ppo", "PPO", {})),
               ("reach", Method("ddpg", "DDPG", ddpg)),
               ("multiball", Method("ppo", "PPO", multi)),
               ("multiball", Method("icm", "ICM-PPO", icm)),
               ("obstacles", Method("icm", "ICM-PPO", icm))),
        budgets={"reduced": 150_000, "full": 600_000}, seeds=(0, 1, 2), metric="return",
        figures=(
            Figure("fig4a", "Figure 4a: average total reward, Reach", ("reach",), ("ppo", "ddpg"),
                   ylabel="average total reward (10 evaluation episodes)"),
            Figure("fig4b", "Figure 4b: finished episodes per 10, Reach", ("reach",), ("ppo", "ddpg"),
                   column="eval/success", scale=10.0, ylabel="episodes of 10 that reached the ball"),
            Figure("fig5a", "Figure 5a: average extrinsic reward, MultiBall", ("multiball",), ("ppo", "icm"),
                   ylabel="average extrinsic reward (evaluation)"),
            Figure("fig5b", "Figure 5b: ICM's forward loss L_F, MultiBall", ("multiball",), ("icm",),
                   column="icm/forward_loss", ylabel="forward loss L_F (training)"),
            Figure("fig6a", "Figure 6: average total reward, MultiBallObstacles", ("obstacles",), ("icm",),
                   ylabel="average total reward (evaluation)"),
            Figure("fig6b", "Figure 6: collisions, MultiBallObstacles", ("obstacles",), ("icm",),
                   column="eval/collisions", ylabel="steps in collision per evaluation episode"),
        ),
        anchors={("reach", "ppo"): "finds the optimum at about 230k",
                 ("reach", "ddpg"): "no optimal trajectory within 600k",
                 ("multiball", "ppo"): "worse than ICM-PPO even after 250k",
                 ("multiball", "icm"): "converges to the second-best ball after 150k",
                 ("obstacles", "icm"): "over 12,000 after 500k (the best ball)"},
        milestones=(
            Milestone("Reach: the first evaluation in which all 10 episodes reach the ball",
                      "eval/success", 1.0,
                      {("reach", "ppo"): "about 230k", ("reach", "ddpg"): "not within 600k"},
                      groups=("reach",)),
            Milestone("MultiBall: the first evaluation in which most episodes reach the second-best ball",
                      "eval/ball_1", 0.6,
                      {("multiball", "icm"): "after 150k (converged there)",
                       ("multiball", "ppo"): "worse even after 250k"}, groups=("multiball", "obstacles")),
            Milestone("The first evaluation in which most episodes reach the best ball",
                      "eval/ball_0", 0.6, {("obstacles", "icm"): "near it after 500k"},
                      groups=("multiball", "obstacles")),
        ),
        final_columns=(("eval/return", "return"), ("eval/success", "success"),
                       ("eval/ball_0", "best ball"), ("eval/ball_1", "second ball"),
                       ("eval/ball_2", "third ball"), ("eval/collisions", "collision steps")),
        notes=(("The report ran each experiment once or twice on the SL simulator's Barrett WAM; "
                "this is explab's own MuJoCo arm with WAM-like links and limits, kinematic "
                "joint-acceleration control at 100 Hz, and balls and obstacles of its own "
                "placing (`src/explab/envs/arm/`), so its numbers compare in shape, not value."),),
    )
