"""The RND thesis's chapter 4 (``rnd-*``): its grid worlds with Random, DQN, PPO, PPO + RND
and explab's tuned PPO + RND (``THESIS_AGENTS``)."""

from __future__ import annotations

import copy

from explab.config import deep_merge
from explab.experiments.presets.thesis import _THESIS_ENV, _THESIS_LABELS, THESIS_AGENTS
from explab.study.model import Figure, Group, Method, Study, register_study

# ------------------------------------------------------------------ the RND thesis (the RND thesis)
_THESIS = "The RND thesis (Walsh, MSc, University of Bath, 2024)"


def _thesis_methods(keys: tuple[str, ...] = ("random", "dqn", "ppo", "rnd", "rnd-tuned")) -> tuple[Method, ...]:
    return tuple(Method(k, _THESIS_LABELS[k], copy.deepcopy(THESIS_AGENTS[k])) for k in keys)


def _thesis_base(**eval_keys: object) -> dict:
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
