"""The studies explab ships: each document's table and figures as a sweep (see
:mod:`explab.experiments.study`). ``explab sweep NAME`` runs one, ``explab report NAME``
writes its results page."""

from __future__ import annotations

import copy

from explab.experiments.presets import DOOM_METHODS, PRESETS
from explab.experiments.study import Figure, Group, Method, Milestone, Study, register_study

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
    fragments = copy.deepcopy(DOOM_METHODS)  # EC pre-trains on 6 % of each budget
    methods = tuple(Method(k, _DOOM_LABELS[k], fragments[k])
                    for k in ("a2c", "icm", "ec", "rnd", "sgem") if k in fragments)
    extra: tuple[tuple[str, Method], ...] = ()
    if "sgem" in DOOM_METHODS:
        d1 = copy.deepcopy(DOOM_METHODS["sgem"])
        d1["intrinsic"]["sgem"] = {**d1["intrinsic"].get("sgem", {}), "delta": 1}
        shared = copy.deepcopy(DOOM_METHODS["sgem"])  # issue 42: the policy's encoder, 1.16x faster
        shared["intrinsic"]["sgem"] = {**shared["intrinsic"].get("sgem", {}), "embed": "policy"}
        extra = (("very_sparse", Method("sgem-delta1", "SGEM (δ = 1)", d1)),
                 ("very_sparse", _sgem_v1()),
                 ("very_sparse", Method("sgem-shared", "SGEM, policy's encoder", shared)))
    paper = {"a2c": (1.0, 0.0, 0.0), "icm": (1.0, 0.667, 0.686), "ec": (1.0, 1.0, 0.755),
             "rnd": (1.0, 1.0, 1.0), "sgem": (1.0, 1.0, 1.0)}
    # The paper's dense curves saturate well before 10M: 2M steps a dense cell at the full
    # budget (issue 47), so that Table 1's dense column costs a fifth of the others.
    groups = (Group("dense", "dense", "vizdoom:MyWayHome-Dense", budgets={"full": 2_000_000}),
              Group("sparse", "sparse", "vizdoom:MyWayHome-Sparse"),
              Group("very_sparse", "very sparse", "vizdoom:MyWayHome-VerySparse"))
    return Study(
        name="vizdoom",
        title="ViZDoom MyWayHome: success ratio with dense, sparse and very sparse reward",
        paper="the SGEM paper (Yin et al., AAAI 2021), Table 1 and Figures 5 and 8",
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
        diagnostic_steps=(0.1, 0.25, 0.5, 1.0),
        notes=(
            ("SGEM is the version the bonus-health check passes (RND's whitened target, the "
             "expected error under q as the bonus); 'SGEM, first version' is the one before "
             "(raw target, the error at the posterior mean, β = 0.1), whose 10M run is archived "
             "under `sgem-v1`."),
            ("Pathak et al. (2017), ICM + A3C: 100 % success on sparse; on very sparse a perfect "
            "score in 66 % of runs. Plain A3C never succeeds on sparse or very sparse."),
            ("The paper trains each method for 10M steps (6 runs each) with LSTM-A3C; EC's curves "
            "are shifted by its 0.6M pre-training frames. Its success ratio at 10M steps is "
            "the table's 'paper' column."),
            ("Here EC pre-trains its R-network on random-policy steps, 6 % of its budget as in the "
             "paper (0.6M of 10M), counted in its steps; the others train from step 0. Runs "
             "archived before 2026-12-22 pre-trained on 60k steps at every budget."),
            ("Ours: LSTM-A2C (16 envs × 20-step rollouts, RMSprop 7e-4) in place of LSTM-A3C, "
             "two seeds a cell; see the vizdoom-* presets for every setting."),
        ),
    )


def _sgem_v1() -> Method:
    """SGEM as it was before the bonus-health check (``explab.intrinsic.sgem.LEGACY``)."""
    from explab.intrinsic.sgem import LEGACY

    v1 = copy.deepcopy(DOOM_METHODS["sgem"])
    v1["intrinsic"]["sgem"] = {**v1["intrinsic"].get("sgem", {}), **LEGACY}
    return Method("sgem-v1", "SGEM, first version", v1)


def _doom_pilot(name: str, title: str, methods: tuple[Method, ...], note: str,
                anchors: dict[tuple[str, str], float] | None = None) -> Study:
    """A 1M-step, one-seed pilot on very sparse MyWayHome, read beside the 10M runs."""
    return Study(
        name=name,
        title=title,
        paper="the SGEM paper (Yin et al., AAAI 2021), Table 1's very sparse column (at 10M)",
        base=_doom_base(),
        groups=(Group("very_sparse", "very sparse", "vizdoom:MyWayHome-VerySparse"),),
        methods=methods,
        budgets={"reduced": 1_000_000, "full": 1_000_000},
        seeds=(0,),
        figures=(Figure("success", "Success ratio during training", ("very_sparse",),
                        tuple(m.key for m in methods)),),
        anchors=anchors or {},
        paper_steps=10_000_000,
        heatmap_group="very_sparse",
        diagnostic_steps=(0.25, 0.5, 1.0),
        notes=(note,),
    )


@register_study
def study_vizdoom_pilot() -> Study:
    """The pilot before the 10M runs: very sparse MyWayHome, 1M steps, the first SGEM, the
    fixed one and RND, with each bonus's diagnostics at 0.25, 0.5 and 1M steps."""
    methods = (Method("sgem", "SGEM", copy.deepcopy(DOOM_METHODS["sgem"])), _sgem_v1(),
               Method("rnd", "RND", copy.deepcopy(DOOM_METHODS["rnd"])))
    return _doom_pilot(
        "vizdoom-pilot", "ViZDoom very sparse MyWayHome, 1M steps: SGEM before and after its fix, and RND",
        methods,
        ("The paper gives no 1M numbers: its very sparse column is at 10M steps (100 % for "
         "SGEM and RND). The pilot checks that the fixed bonus keeps exploring before the "
         "10M runs: coverage, visit spread and the bonus's own curves."),
        anchors={("very_sparse", "sgem"): 1.0, ("very_sparse", "rnd"): 1.0})


@register_study
def study_vizdoom_bf16() -> Study:
    """Issue 42's pilot: very sparse MyWayHome, 1M steps, SGEM, RND and ICM with
    ``precision=bf16``, to set beside the fp32 10M runs' first 1M (benchmarks/curve_compare.py)
    before bf16 becomes a preset's default."""
    methods = tuple(Method(k, f"{_DOOM_LABELS[k]} (bf16)", {**copy.deepcopy(DOOM_METHODS[k]), "precision": "bf16"})
                    for k in ("sgem", "rnd", "icm"))
    return _doom_pilot(
        "vizdoom-bf16", "ViZDoom very sparse MyWayHome, 1M steps: SGEM, RND and ICM with bf16 autocast",
        methods,
        ("A pilot of the arithmetic, not of the methods: each run is its fp32 preset with "
         "precision=bf16; the fp32 side is the 10M runs' first 1M (docs/performance.md)."))


# ------------------------------------------------------------------ the RND thesis (the RND thesis)
_THESIS = "The RND thesis (Walsh, MSc, University of Bath, 2024)"


def _thesis_methods(keys: tuple[str, ...] = ("random", "dqn", "ppo", "rnd", "rnd-tuned")) -> tuple[Method, ...]:
    from explab.experiments.presets import _THESIS_LABELS, THESIS_AGENTS

    return tuple(Method(k, _THESIS_LABELS[k], copy.deepcopy(THESIS_AGENTS[k])) for k in keys)


def _thesis_base(**eval_keys: object) -> dict:
    from explab.experiments.presets import _THESIS_ENV

    base = copy.deepcopy(_THESIS_ENV)
    base["eval"].update(eval_keys)
    base["checkpoint_every_steps"] = 100_000
    return base


def _thesis_notes(base: dict) -> tuple[str, ...]:
    """The notes every thesis page carries, with the evaluation its study runs."""
    ev = base["eval"]
    evaluation = (f"evaluation every {ev['every_steps'] // 1000}k steps over {ev['episodes']} "
                  "episodes on a separate, identical env" if ev["episodes"] else
                  "no evaluation (there is no reward)")
    note = (f"Every agent sees the RGB partial view through the thesis's fixed, untrained CNN "
            f"(minigrid.features=thesis_cnn) and trains an MLP on its flattened features; "
            f"{evaluation}. See the thesis-* presets and "
            "explab.experiments.presets.THESIS_AGENTS for every setting and what was chosen "
            "where Appendix A is silent.")
    return (note,)


@register_study
def study_rnd_sequential_rooms() -> Study:
    """Thesis §4.1.1, Figures 4.1 and 4.2: sequential rooms, four agents, 400k steps."""
    methods = _thesis_methods()
    base = _thesis_base()
    return Study(
        name="rnd-sequential-rooms", title="Sequential rooms: Random, DQN, PPO and PPO + RND",
        paper=f"{_THESIS}, §4.1.1, Figures 4.1 and 4.2", base=base,
        groups=(Group("seqrooms", "sequential rooms", "minigrid:MiniGrid-SequentialRooms-v0"),),
        methods=methods, budgets={"reduced": 400_000, "full": 400_000}, seeds=tuple(range(10)),
        metric="return",
        figures=(Figure("fig4_1", "Figure 4.1: extrinsic reward, sequential rooms", ("seqrooms",),
                        tuple(m.key for m in methods)),),
        anchors={("seqrooms", "rnd"): "0.62 at 400k (best of the four)",
                 ("seqrooms", "ppo"): "reaches the goal regularly, below RND",
                 ("seqrooms", "dqn"): "0 (never in evaluation)",
                 ("seqrooms", "random"): "0 (never in evaluation)",
                 ("seqrooms", "rnd-tuned"): "goal: ≥ 0.9 in all 10 seeds"},
        notes=_thesis_notes(base),
    )


def _thesis_sparse(name: str, group: Group, what: str, fig: str, anchors: dict) -> Study:
    """One of the thesis's sparse-reward experiments at 800k steps (and 5M for RND,
    ``--budget continuation --only '*/rnd' '*/rnd-tuned'``): every agent, 10 seeds."""
    methods = _thesis_methods()
    base = _thesis_base(every_steps=50_000)
    return Study(
        name=name, title=f"{group.label} (seed 1): Random, DQN, PPO and PPO + RND",
        paper=f"{_THESIS}, {what}", base=base, groups=(group,),
        methods=methods, budgets={"reduced": 800_000, "full": 800_000, "continuation": 5_000_000},
        seeds=tuple(range(10)), metric="return",
        figures=(Figure(fig, f"Extrinsic reward, {group.label}", (group.key,),
                        tuple(m.key for m in methods)),),
        anchors={(group.key, m): text for m, text in anchors.items()}, notes=_thesis_notes(base))


@register_study
def study_rnd_multiroom() -> Study:
    """Thesis §4.1.2, Figures 4.3 and 4.4: MultiRoom-N6 (seed 1)."""
    return _thesis_sparse(
        "rnd-multiroom", Group("n6", "MultiRoom-N6", "minigrid:MiniGrid-MultiRoom-N6-v0"),
        "§4.1.2, Figures 4.3 and 4.4", "fig4_3",
        {"rnd": "a small reward from 375k; never solved, not by 5M", "ppo": "0", "dqn": "0",
         "random": "0", "rnd-tuned": "goal: solved in ≥ 8 of 10 seeds within 5M"})


@register_study
def study_rnd_keycorridor() -> Study:
    """Thesis §4.1.3, Figure 4.5: KeyCorridorS5R3 (seed 1)."""
    never = "0 (no agent reaches the goal)"
    return _thesis_sparse(
        "rnd-keycorridor", Group("s5r3", "KeyCorridorS5R3", "minigrid:MiniGrid-KeyCorridorS5R3-v0"),
        "§4.1.3, Figure 4.5", "fig4_5",
        {"random": never, "dqn": never, "ppo": never, "rnd": never, "rnd-tuned": "goal: solved"})


@register_study
def study_rnd_double_spiral() -> Study:
    """Thesis §4.2.1, Figures 4.6 and 4.7: the double spiral without reward, maps per run,
    and the detachment problem as numbers (each spiral's share explored, centres reached)."""
    base = _thesis_base(episodes=0)
    return Study(
        name="rnd-double-spiral", title="Double spiral, no reward: the detachment problem",
        paper=f"{_THESIS}, §4.2.1, Figures 4.6 and 4.7", base=base,
        groups=(Group("spiral", "double spiral", "minigrid:MiniGrid-DoubleSpiral-v0"),),
        methods=_thesis_methods(("random", "dqn", "ppo", "rnd")),
        budgets={"reduced": 800_000, "full": 800_000}, seeds=tuple(range(6)), metric="return",
        per_run_maps=("spiral",),
        notes=(("The thesis: Random, DQN and PPO explore both spirals about evenly (3 runs "
                "each); RND reaches one spiral's centre in 300k–400k steps and only partly "
                "explores the other, in each of 6 runs."),
               *_thesis_notes(base)),
    )


def _generalisation(hidden: list[int], freeze: int, rnd_lr: float) -> dict:
    from explab.config import deep_merge
    from explab.experiments.presets import THESIS_AGENTS

    return deep_merge(copy.deepcopy(THESIS_AGENTS["rnd"]), {
        "model": {"hidden": hidden, "freeze_actor_layers": freeze},
        "intrinsic": {"ext_coef": 0.98, "int_coef": 0.02, "rnd": {"lr": rnd_lr, "hidden": hidden}}})


@register_study
def study_rnd_pretrain_multiroom() -> Study:
    """Thesis §4.3.1, Figures 4.8–4.10: PPO + RND pre-trained on the first four rooms of
    MultiRoom-N6 (seed 1), then continued on N6 with its weights, against the same
    configuration from scratch: [128, 128, 128] layers, intrinsic weight 0.02, and the
    actor's first layer frozen on N6 (trained during pre-training, so what it learnt there
    is kept)."""
    pre = _generalisation([128, 128, 128], 0, 1e-4)
    cont = _generalisation([128, 128, 128], 1, 1e-4)
    n4, n6 = "n4", "n6"
    base = _thesis_base(every_steps=50_000)
    return Study(
        name="rnd-pretrain-multiroom", title="Generalisation: MultiRoom N4 pre-training, then N6",
        paper=f"{_THESIS}, §4.3.1, Figures 4.8–4.10", base=base,
        groups=(Group(n4, "MultiRoom-N4 (pre-training)", "minigrid:MiniGrid-MultiRoom-N4-Pretrain-v0",
                      budgets={"reduced": 300_000, "full": 300_000}),
                Group(n6, "MultiRoom-N6", "minigrid:MiniGrid-MultiRoom-N6-v0")),
        methods=(), extra=((n4, Method("pretrain", "PPO + RND, pre-training", pre)),
                           (n6, Method("pretrained", "PPO + RND, pre-trained on N4", cont,
                                       init_from=f"{n4}/pretrain")),
                           (n6, Method("scratch", "PPO + RND, from scratch", cont))),
        budgets={"reduced": 800_000, "full": 800_000}, seeds=tuple(range(10)), metric="return",
        figures=(Figure("fig4_8", "Figure 4.8: pre-training on N4", (n4,), ("pretrain",)),
                 Figure("fig4_9", "Figure 4.9: N6 with and without pre-training", (n6,),
                        ("pretrained", "scratch"))),
        anchors={(n4, "pretrain"): "solved within 250k",
                 (n6, "pretrained"): "finds the reward more reliably from 700k; not solved",
                 (n6, "scratch"): "reaches room 6 by 400k; not solved"},
        notes=_thesis_notes(base),
    )


@register_study
def study_rnd_pretrain_keycorridor() -> Study:
    """Thesis §4.3.2, Figures 4.11–4.13: PPO + RND pre-trained on KeyCorridorS3R3 (seed 1),
    continued on S4R3 and S5R3, against from scratch; predictor lr 5e-5, intrinsic weight
    0.02, two [64, 64] layers (the thesis's results are with those)."""
    cfg = _generalisation([64, 64], 0, 5e-5)
    base = _thesis_base(every_steps=50_000)
    return Study(
        name="rnd-pretrain-keycorridor", title="Generalisation: KeyCorridor S3R3 pre-training, then S4R3 and S5R3",
        paper=f"{_THESIS}, §4.3.2, Figures 4.11–4.13", base=base,
        groups=(Group("s3r3", "KeyCorridorS3R3 (pre-training)", "minigrid:MiniGrid-KeyCorridorS3R3-v0",
                      budgets={"reduced": 400_000, "full": 400_000}),
                Group("s4r3", "KeyCorridorS4R3", "minigrid:MiniGrid-KeyCorridorS4R3-v0"),
                Group("s5r3", "KeyCorridorS5R3", "minigrid:MiniGrid-KeyCorridorS5R3-v0")),
        methods=(), extra=(("s3r3", Method("pretrain", "PPO + RND, pre-training", cfg)),
                           *((g, Method("pretrained", "PPO + RND, pre-trained on S3R3", cfg,
                                        init_from="s3r3/pretrain")) for g in ("s4r3", "s5r3")),
                           *((g, Method("scratch", "PPO + RND, from scratch", cfg)) for g in ("s4r3", "s5r3"))),
        budgets={"reduced": 800_000, "full": 800_000}, seeds=tuple(range(10)), metric="return",
        figures=(Figure("fig4_11", "Figure 4.11: pre-training on S3R3", ("s3r3",), ("pretrain",)),
                 Figure("fig4_12_13", "S4R3 and S5R3 with and without pre-training", ("s4r3", "s5r3"),
                        ("pretrained", "scratch"))),
        anchors={("s3r3", "pretrain"): "solved",
                 ("s4r3", "pretrained"): "0: opens the door, never picks up the ball",
                 ("s4r3", "scratch"): "0: opens the door, never picks up the ball",
                 ("s5r3", "pretrained"): "0: never opens the locked door",
                 ("s5r3", "scratch"): "0: never opens the locked door"},
        notes=_thesis_notes(base),
    )


def _arm_fragment(preset: str) -> dict:
    """A preset's settings beyond the arm study's base (arm-ppo), and what it must undo."""
    cfg = copy.deepcopy(PRESETS[preset])
    cfg.pop("name")
    cfg.get("env", {}).pop("id", None)  # the group's
    return cfg


@register_study
def study_arm() -> Study:
    """Seed 002's Figures 4-6 on explab's 7-DOF arm: DDPG against PPO with the dense reward
    (Reach), PPO against ICM-PPO with three balls and sparse rewards (MultiBall, goal ranges
    6 times wider), ICM-PPO with obstacles (MultiBallObstacles)."""
    base = _arm_fragment("arm-ppo")
    ddpg = _arm_fragment("arm-ddpg")
    ddpg.update({"normalize_reward": False, "model": {"separate_critic": False}})  # PPO's, in the base
    multi = {"arm": {"goal_range_scale": 6.0}}
    icm = {**_arm_fragment("arm-multiball-icm")}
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
                "placing (`src/explab/envs/arm.py`), so its numbers compare in shape, not value."),),
    )


# ------------------------------------------------- lab3d: DeepMind Lab's levels (issue 28)
#: Stairway to Melon's training curves and milestones: the mean over the last 100 episodes
#: (about 50k steps of 16 envs), so that a checkpoint's short row of one or two episodes
#: (the first seed's LSTM-A2C "reached" 80 % at 60k on a one-episode row) is not a success ratio
STAIRWAY_WINDOW = 100
#: Explore Goal Locations' episodes all last 1,350 steps, so 16 envs end theirs together: 32
#: episodes are the last two batches (about 43k steps)
EXPLORE_WINDOW = 32


def _lab3d_base() -> dict:
    """The lab3d-* presets' LSTM-A2C; evaluation every 100k steps (10 episodes on 4 envs), a
    metrics row per 20k steps (each averages some 200 training episodes of Stairway, 20 of
    Explore), which the figures and milestones read. On the levels, actions and frames the
    archived runs played (``lab3d.layout=v1``, ``doom4``, ``gray42``), so that a seed added
    later matches them: issue 44 moves the studies to DeepMind Lab's levels after its ablation."""
    from explab.experiments.presets import PRESETS

    base = copy.deepcopy(PRESETS["lab3d-a2c"])
    base.pop("name")
    base["eval"] = {"every_steps": 100_000, "episodes": 10, "num_envs": 4, "deterministic": False}
    base["log_every_steps"] = 20_000
    base["lab3d"] = {**base.get("lab3d", {}), "layout": "v1", "action_set": "doom4", "obs": "gray42"}
    return base


def _lab3d_methods() -> tuple[Method, ...]:
    from explab.experiments.presets import LAB3D_METHODS

    labels = {**_DOOM_LABELS, "a2c": "LSTM-A2C"}
    return tuple(Method(k, labels[k], copy.deepcopy(LAB3D_METHODS[k]))
                 for k in ("a2c", "icm", "ec", "rnd", "sgem"))


def _preset_of(methods: tuple[Method, ...], key: str) -> dict:
    """A copy of method ``key``'s config fragment, for an ablation cell to change."""
    return next(copy.deepcopy(m.preset) for m in methods if m.key == key)


_LAB3D_NOTES = (
    ("DeepMind Lab cannot be installed here, so both levels are explab's rebuilds on ViZDoom "
     "(`lab3d:`, `src/explab/envs/lab3d.py`): labmaze's mazes as DeepMind Lab draws them, "
     "128 map units a cell, the goal a lamp; the stairway from the level's description. Same "
     "frames, actions and action repeat as the ViZDoom study; numbers compare in shape, not "
     "value. These are explab's first drawings (`lab3d.layout=v1`, `lab3d.action_set=doom4`); "
     "issue 44 rebuilt both levels as DeepMind Lab builds them (the suite's default now), for "
     "the runs after its ablation."),
    ("Ours: LSTM-A2C (16 envs × 20-step rollouts, RMSprop 7e-4) in place of LSTM-A3C, the "
     "ViZDoom study's settings; SGEM with δ = 3 as the paper uses for DeepMind Lab, the "
     "version issue 26 fixed; EC pre-trains its R-network on random-policy steps, 0.6/1.7 of "
     "the budget, counted in its steps (the paper shifts EC's curves by its 0.6M frames)."),
)


def _entropy_figure(key: str, group: str, methods: tuple[str, ...]) -> Figure:
    """The policy's entropy per update: a run whose reward falls to 0 and stays there has
    usually collapsed onto one action, which the bonus and the returns alone do not show."""
    return Figure(key, "Policy entropy (training, per update)", (group,), methods,
                  column="loss/ent", ylabel="policy entropy (nats; 4 actions, uniform 1.39)")


@register_study
def study_lab3d_explore() -> Study:
    """Seed 000's Figure 6: Explore Goal Locations (small), a fresh maze each episode, 1.7M
    steps; the training episode reward of LSTM-A2C, ICM, EC, RND and SGEM."""
    methods = _lab3d_methods()
    keys = tuple(m.key for m in methods)
    group = Group("small", "Explore Goal Locations (small)", "lab3d:ExploreGoalLocations-Small")
    # The test of the page's diagnosis (SGEM's bonus pays for walls seen close up and outweighs
    # the goal's +10): SGEM with its bonus's advantage weighed a quarter (int_coef 0.25 beside
    # ext_coef 2). If the wall-hugging is the bonus outweighing the reward, this one learns.
    quarter = _preset_of(methods, "sgem")
    quarter["intrinsic"]["int_coef"] = 0.25
    weak = Method("sgem-quarter", "SGEM, bonus × 0.25", quarter)
    shown = (*keys, weak.key)
    return Study(
        name="lab3d-explore",
        title="DeepMind Lab's Explore Goal Locations, rebuilt: episode reward with a fresh maze each episode",
        paper="the SGEM paper (Yin et al., AAAI 2021), Figure 6",
        base=_lab3d_base(),
        groups=(group,),
        methods=methods,
        budgets={"reduced": 500_000, "full": 1_700_000},
        metric="return",
        figures=(
            Figure("fig6", "Figure 6: training episode reward (+10 a goal reached)", ("small",), shown,
                   column="train/episode_return", window=EXPLORE_WINDOW,
                   ylabel=f"episode reward (training, last {EXPLORE_WINDOW} episodes)"),
            Figure("fig6_eval", "Evaluation episode reward", ("small",), shown,
                   ylabel="episode reward (10 evaluation episodes)"),
            Figure("fig6_goals", "Goals reached per episode (training)", ("small",), shown,
                   column="train/goals", window=EXPLORE_WINDOW,
                   ylabel=f"goals reached per episode (last {EXPLORE_WINDOW})"),
            _entropy_figure("fig6_entropy", "small", shown),
        ),
        extra=(("small", weak),),
        anchors={("small", "sgem"): "above 20 (within 1.3M)", ("small", "a2c"): "levels off around 10",
                 ("small", "icm"): "below SGEM", ("small", "rnd"): "below SGEM",
                 ("small", "ec"): "below SGEM (0.6M of pre-training)"},
        milestones=(
            Milestone("Training episode reward above 20", "train/episode_return", 20.0,
                      {("small", "sgem"): "within 1.3M", ("small", "a2c"): "never (about 10)"},
                      window=EXPLORE_WINDOW),
            Milestone("Training episode reward above 10", "train/episode_return", 10.0,
                      {("small", "a2c"): "reaches about 10 and stays"}, window=EXPLORE_WINDOW),
        ),
        final_columns=(("eval/return", "return"), ("eval/success", "goal reached"),
                       ("eval/goals", "goals per episode")),
        heatmap_group="small",
        final_checkpoint=False,  # curves only: 20 short runs' agents are not worth their MB
        notes=(("The paper: SGEM scores above 20 within 1.3M steps and well above ICM and RND; "
                "LSTM-A3C converges to about 10; EC spends 0.6M frames pre-training. It gives "
                "curves, not a table; its words are the 'paper' column."),
               ("The goal is drawn once per episode and stays put; each time it is reached the "
                "agent gets +10 and respawns at a random spawn cell (DeepMind Lab's level "
                "script, which the paper ran; its text says 'the next random goal')."),
               *_LAB3D_NOTES),
    )


@register_study
def study_lab3d_stairway() -> Study:
    """Seed 000's Figure 7: Stairway to Melon; the cumulative episode reward and the success
    ratio (the melon reached) of LSTM-A2C, ICM, EC, RND and SGEM."""
    methods = _lab3d_methods()
    keys = tuple(m.key for m in methods)
    group = Group("stairway", "Stairway to Melon", "lab3d:StairwayToMelon")
    # The guard against the collapse docs/results.md diagnoses (the melon's +40 in one step
    # moved a saturating policy update): SGEM with the extrinsic reward scaled by its return's
    # running std. Not clipping, as Pathak's A3C does: at +-1 the melon would be worth one apple.
    normed = _preset_of(methods, "sgem")
    normed["normalize_reward"] = True
    guard = Method("sgem-norm", "SGEM, reward normalised", normed)
    shown = (*keys, guard.key)
    return Study(
        name="lab3d-stairway",
        title="DeepMind Lab's Stairway to Melon, rebuilt: reward and melon success with apple distractions",
        paper="the SGEM paper (Yin et al., AAAI 2021), Figure 7",
        base=_lab3d_base(),
        groups=(group,),
        methods=methods,
        budgets={"reduced": 500_000, "full": 1_000_000},
        metric="return",
        figures=(
            Figure("fig7_reward", "Figure 7 (top): cumulative episode reward (training)", ("stairway",),
                   shown, column="train/episode_return", window=STAIRWAY_WINDOW,
                   ylabel=f"episode reward (training, last {STAIRWAY_WINDOW} episodes)"),
            Figure("fig7_success", "Figure 7 (bottom): navigation success ratio (training)", ("stairway",),
                   shown, column="train/success", window=STAIRWAY_WINDOW,
                   ylabel=f"melon reached (last {STAIRWAY_WINDOW} training episodes)"),
            Figure("fig7_apples", "Apples eaten per episode (training)", ("stairway",), shown,
                   column="train/apples", window=STAIRWAY_WINDOW,
                   ylabel=f"apples per episode, of 14 (last {STAIRWAY_WINDOW} episodes)"),
            _entropy_figure("fig7_entropy", "stairway", shown),
        ),
        extra=(("stairway", guard),),
        anchors={("stairway", "sgem"): "above 80 % success within 0.2M",
                 ("stairway", "a2c"): "success below 50 %",
                 ("stairway", "icm"): "progresses slowly", ("stairway", "rnd"): "progresses slowly",
                 ("stairway", "ec"): "progresses slowly"},
        milestones=(
            Milestone("Melon success ratio above 80 % (training)", "train/success", 0.8,
                      {("stairway", "sgem"): "within 0.2M, at least 3× faster than the others",
                       ("stairway", "a2c"): "never (below 50 %)"}, window=STAIRWAY_WINDOW),
            Milestone("Melon success ratio above 50 % (training)", "train/success", 0.5,
                      {("stairway", "a2c"): "never"}, window=STAIRWAY_WINDOW),
        ),
        final_columns=(("eval/return", "return"), ("eval/success", "melon reached"),
                       ("eval/apples", "apples")),
        heatmap_group="stairway",
        final_checkpoint=False,  # curves only: 20 short runs' agents are not worth their MB
        notes=(("The paper: LSTM-A3C converges to a success ratio below 50 %; SGEM passes 80 % "
                "within 0.2M steps, at least 3× as fast as the baselines. The text does not give "
                "Figure 7's x-axis; 1M steps ('full') covers the claim and 3× it."),
               ("Apples +1 each (14, on the dead-end corridor), the lemon -1 (on the way to the "
                "stairs), the melon +20, which ends the episode; 525 agent steps. The melon's "
                "end and the 525 steps are the paper's settings, not DeepMind Lab's: its level "
                "script (`stairway_to_melon.lua`) runs 60 s and restarts the map at the melon."),
               *_LAB3D_NOTES),
    )
