"""Where a study's runs stand: a cell's last checkpointed step, whether a run is done at a
target or still under way, and whether an existing run has the study's settings."""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

from explab.config import RESUME_KEYS, Config, EvalConfig, build_config, flatten, load_yaml
from explab.errors import ConfigError, ExplabError
from explab.registry import LEARNERS, METHODS, SUITES, load_components, split_env_id
from explab.training.checkpoint import step_files


def cell_status(run_dir: Path) -> int | None:
    """The last checkpointed step of a cell's run (None: not started)."""
    if not (run_dir / "config.yaml").is_file():
        return None
    files = step_files(run_dir / "checkpoints")
    return files[-1][0] if files else 0


def reached(step: int | None, target: int) -> bool:
    """Whether a run that got to ``step`` is done at ``target`` steps: only at the target or
    past it. The trainer rounds its updates up, so a finished run is never short of it; one
    that is (an older run, rounded down) trains on to it."""
    return step is not None and step >= target


def under_way(last: int, update: int, target: int) -> bool:
    """Whether a run that has logged up to ``last``, in steps of ``update`` between log rows,
    is still short of ``target``: by a whole row or more. An older trainer rounded its updates
    down, so a run it finished can be up to one update short; that one is done, not under way."""
    return target - last >= max(update, 1)


def scaled_eval(data: dict[str, Any], scale: float) -> dict[str, Any]:
    """``data`` with its evaluation scaled as its budget is (``--budget-scale``), so that
    evaluation takes the same share of a quick version as of the full run: sqrt(scale) times
    as many evaluation points (``eval.every_steps`` times sqrt(scale) over scale times the
    steps), each of sqrt(scale) times the episodes (at least one; ``eval.num_envs`` no more
    than those). Scaling the cadence alone kept every evaluation of the full run: at 0.05,
    rnd-sequential-rooms' Random and DQN cells evaluated 15 times the steps they trained."""
    if scale == 1.0:
        return data
    ev = data.setdefault("eval", {})
    factor = math.sqrt(scale)
    every = int(ev.get("every_steps", EvalConfig.every_steps))
    if every > 0:
        ev["every_steps"] = max(1, round(every * factor))
    episodes = int(ev.get("episodes", EvalConfig.episodes))
    if episodes > 0:
        ev["episodes"] = max(1, round(episodes * factor))
        ev["num_envs"] = min(int(ev.get("num_envs", EvalConfig.num_envs)), ev["episodes"])
    return data


def config_changes(run_dir: Path, data: dict[str, Any]) -> list[str]:
    """The keys whose value in the run's saved config differs from ``data``'s, leaving out the
    ones a resume may change, when checkpoints are written and where the run lives. A sweep
    that skipped or resumed such a run would report numbers from settings the study no
    longer has."""
    try:
        saved = flatten(Config.from_dict(load_yaml(run_dir / "config.yaml")).to_dict())
    except (OSError, ExplabError) as err:
        raise ConfigError(f"{run_dir}: its config.yaml cannot be read ({err}). Delete the run "
                          "directory to run it again") from None
    wanted = flatten(build_config(data).to_dict())
    # when checkpoints are kept and evaluations run (on envs and an RNG of their own), and
    # how many episodes on how many envs, change nothing a run trains, and a resume keeps its
    # own: a quick sweep (--budget-scale, its evaluations scaled) extends to the full one
    ignored = {*RESUME_KEYS, "run_root", "init_from", "checkpoint_every_steps", "keep_checkpoints",
               "eval.every_steps", "eval.episodes", "eval.num_envs"}
    used = _sections_used(wanted)
    return sorted(k for k in saved.keys() | wanted.keys()
                  if k not in ignored and used(k) and saved.get(k) != wanted.get(k))


def _sections_used(flat: dict[str, Any]) -> Callable[[str], bool]:
    """Whether a key can change what the run computes: the sections of other suites, other
    learners and other bonuses cannot (a ViZDoom run's ``lab3d.*`` keys are never read), so
    a section that grew or lost a key since a run was made does not disown the run."""
    load_components()
    suite = split_env_id(str(flat.get("env.id", "")))[0]
    unused = {s for s in SUITES.sections() if s != suite}
    unused |= {a for a in LEARNERS.sections() if a != flat.get("algo")}
    method = flat.get("intrinsic.method")
    unused |= {f"intrinsic.{m}" for m in METHODS.sections() if m != method}

    def used(key: str) -> bool:
        head = key.split(".", 1)[0]
        two = ".".join(key.split(".", 2)[:2])
        return head not in unused and two not in unused

    return used


def settings_changed(run_dir: Path, data: dict[str, Any]) -> str | None:
    """One line for a run made with other settings than the study's, else None."""
    changes = config_changes(run_dir, data)
    if not changes:
        return None
    shown = ", ".join(changes[:6]) + (f" and {len(changes) - 6} more" if len(changes) > 6 else "")
    return f"{run_dir} was made with other settings than the study now has ({shown})"

