"""The lab3d studies: the SGEM paper's Figures 6 and 7 (``lab3d-explore``, ``lab3d-stairway``)
on explab's rebuilds of DeepMind Lab's levels, on the ``lab3d-*`` presets."""

from __future__ import annotations

import copy

from explab.experiments.presets import PRESETS
from explab.experiments.presets.lab3d import LAB3D_METHODS
from explab.experiments.studies.vizdoom import DOOM_LABELS
from explab.study.model import Figure, Group, Method, Milestone, Study, register_study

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
    base = copy.deepcopy(PRESETS["lab3d-a2c"])
    base.pop("name")
    base["eval"] = {"every_steps": 100_000, "episodes": 10, "num_envs": 4, "deterministic": False}
    base["log_every_steps"] = 20_000
    base["lab3d"] = {**base.get("lab3d", {}), "layout": "v1", "action_set": "doom4", "obs": "gray42"}
    return base


def _lab3d_methods() -> tuple[Method, ...]:
    labels = {**DOOM_LABELS, "a2c": "LSTM-A2C"}
    return tuple(Method(k, labels[k], copy.deepcopy(LAB3D_METHODS[k]))
                 for k in ("a2c", "icm", "ec", "rnd", "sgem"))


def _preset_of(methods: tuple[Method, ...], key: str) -> dict:
    """A copy of method ``key``'s config fragment, for an ablation cell to change."""
    return next(copy.deepcopy(m.preset) for m in methods if m.key == key)


_LAB3D_NOTES = (
    ("DeepMind Lab cannot be installed here, so both levels are explab's rebuilds on ViZDoom "
     "(`lab3d:`, `src/explab/envs/lab3d/`): labmaze's mazes as DeepMind Lab draws them, "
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


#: the ladder's layouts: the archived runs' level, actions and frames (issue 44's "today's
#: map"), then DeepMind Lab's level with its 9 actions (the suite's defaults)
LADDER_LAYOUTS: dict[str, tuple[str, str]] = {"v1": ("v1", "doom4"), "dmlab": ("dmlab", "dmlab")}
#: the rungs, easiest first: lab3d.fruit and its label
LADDER_RUNGS: dict[str, tuple[str, str]] = {
    "melon": ("melon", "(a) the melon alone"),
    "lemon-melon": ("lemon_melon", "(b) the lemon and the melon"),
    "all": ("all", "(c) the whole level"),
}


@register_study
def study_lab3d_ladder() -> Study:
    """Issue 44's ladder: LSTM-A2C without a bonus on Stairway to Melon with fruit taken
    away, to tell a learner that cannot keep a +20 reward from one that the apples distract."""
    base = _lab3d_base()
    base["eval"] = {**base["eval"], "every_steps": 50_000, "episodes": 20}
    base["log_every_steps"] = 5_000  # a learnt melon run ends 100 episodes in ~4k steps
    groups = tuple(Group(key, f"Stairway to Melon, lab3d.layout={layout}, {actions} actions",
                         "lab3d:StairwayToMelon",
                         preset={"lab3d": {"layout": layout, "action_set": actions, "obs": "gray42"}})
                   for key, (layout, actions) in LADDER_LAYOUTS.items())
    methods = tuple(Method(key, label, {"lab3d": {"fruit": fruit}})
                    for key, (fruit, label) in LADDER_RUNGS.items())
    keys, shown = tuple(LADDER_RUNGS), tuple(LADDER_LAYOUTS)
    win = STAIRWAY_WINDOW
    return Study(
        name="lab3d-ladder",
        title="Stairway to Melon's ladder: LSTM-A2C with the fruit taken away",
        paper="issue 44 (why no agent keeps the melon), on the SGEM paper's Figure 7 level",
        base=base,
        groups=groups,
        methods=methods,
        budgets={"reduced": 300_000, "full": 300_000},
        seeds=(0,),
        metric="return",
        figures=(
            Figure("ladder_success", "Melon success (training)", shown, keys, column="train/success",
                   window=win, ylabel=f"melon reached (last {win} training episodes)"),
            Figure("ladder_reward", "Episode reward (training)", shown, keys,
                   column="train/episode_return", window=win,
                   ylabel=f"episode reward (training, last {win} episodes)"),
            Figure("ladder_apples", "Apples eaten per episode (training)", shown, ("all",),
                   column="train/apples", window=win, ylabel=f"apples per episode (last {win})"),
            Figure("ladder_value_loss", "Value loss (training, per update)", shown, keys,
                   column="loss/v_ext", ylabel="value loss (per update)"),
            Figure("ladder_entropy", "Policy entropy (training, per update)", shown, keys,
                   column="loss/ent", ylabel="policy entropy (nats)"),
        ),
        anchors={(g, "melon"): "≥ 90 % melon success, or the learner is wrong (issue 44)" for g in shown},
        milestones=(
            Milestone("Melon success above 90 % (training)", "train/success", 0.9,
                      {(g, "melon"): "by 300k, or the learner is wrong for this reward" for g in shown},
                      window=win),
            Milestone("Melon success above 50 % (training)", "train/success", 0.5, window=win),
        ),
        final_columns=(("eval/return", "return"), ("eval/success", "melon reached"),
                       ("eval/apples", "apples"), ("eval/length", "steps")),
        heatmap_group="v1",
        final_checkpoint=False,  # curves only; the checkpoints stay in the runs' own folders
        notes=(("The rungs (`lab3d.fruit`): `melon` takes the 14 apples (+1) and the lemon (-1) "
                "off the map, `lemon_melon` the apples only, `all` is the level. The melon +20 "
                "ends the episode; 525 agent steps."),
               ("LSTM-A2C as the lab3d-stairway study's (16 envs × 20-step rollouts, RMSprop "
                "7e-4, γ 0.99, no reward clipping or normalising), seed 0, 300k steps a run. "
                "`v1`: the archived runs' map and ViZDoom's 4 actions; `dmlab`: DeepMind Lab's "
                "map and 9 actions, at its speed."),),
    )
