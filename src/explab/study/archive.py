"""A study's runs, finished or part-way, kept small enough to commit beside its results page.

A sweep spans sessions on machines that are not kept: what a session trained must outlive it,
but checkpoints and full logs are too big to commit. An archived run keeps what a report
reads (the config, the evaluation log, the exploration maps, the few columns of the training
log that the report uses) and the training time, under the same
``<study>/<group>/<method>/seed_<k>`` layout as the runs. ``explab sweep --archive DIR``
skips the cells DIR holds at the budget and archives each local run's progress at every
checkpoint, the finished run last; ``explab report --archive DIR`` reads DIR wherever the
run root has less.
"""

from __future__ import annotations

import csv
import json
import math
import shutil
import time
from pathlib import Path

from explab.core.atomic import atomic_write, atomic_write_text
from explab.registry import METHODS, load_components
from explab.study.progress import run_progress
from explab.training.checkpoint import ARCHIVED_NAME, step_path

#: files a report reads, copied as they are
KEPT = ("config.yaml", "eval.csv", "log.txt", "timing.json", Path("exploration") / "visits.npz")
#: the training log's columns a report reads
COLUMNS = ("step", "train/success", "train/episodes", "train/steps_per_s", "explore/coverage")
#: and every column under these prefixes, with each registered bonus's own (``sgem/kl``,
#: ``rnd/loss``): the diagnostics that say why a bonus did or did not drive exploration
DIAGNOSTIC_PREFIXES = ("intrinsic/", "explore/")
#: and the policy's entropy: a run whose reward fell to 0 and stayed there had usually
#: collapsed onto one action, which neither the bonus nor the returns show
DIAGNOSTIC_COLUMNS = ("loss/ent",)
#: and the learner's gradient norm (``a2c/grad_norm``, ``ppo/grad_norm``): every collapse
#: measured with it opened with one update of 50-1,200x the run's median norm
#: (benchmarks/diagnoses/policy_collapse.py)
DIAGNOSTIC_SUFFIXES = ("/grad_norm",)


def diagnostic_columns(header: list[str]) -> list[str]:
    """The columns of ``header`` that :data:`DIAGNOSTIC_PREFIXES` or a registered method's
    name (``<method>/``) open, :data:`DIAGNOSTIC_COLUMNS` and those :data:`DIAGNOSTIC_SUFFIXES`
    end."""
    load_components()  # the built-in methods, and the plugins' entry points
    prefixes = (*DIAGNOSTIC_PREFIXES, *(f"{name}/" for name in METHODS))
    return [c for c in header
            if c.startswith(prefixes) or c in DIAGNOSTIC_COLUMNS or c.endswith(DIAGNOSTIC_SUFFIXES)]


MARK = "archive.json"
#: the run's latest checkpoint beside its curve, replaced at each archiving (one file a run,
#: so that history gains one copy per commit, not one per checkpoint): an unfinished run's
#: for a fresh machine to resume from (:func:`restore_run`), a finished run's for
#: ``explab eval`` and ``explab render`` from a clone
CHECKPOINT = ARCHIVED_NAME


def training_time(run_dir: Path) -> float:
    """Seconds of training the run's log accounts for: the steps of each update over the
    speed logged with it."""
    total, prev = 0.0, 0.0
    with open(run_dir / "metrics.csv", newline="") as fh:
        for row in csv.DictReader(fh):
            try:
                step, sps = float(row["step"]), float(row.get("train/steps_per_s") or "nan")
            except (KeyError, ValueError):
                continue
            if math.isfinite(sps) and sps > 0:
                total += (step - prev) / sps
            prev = step
    return total


def archive_run(run_dir: Path, dest: Path, step: int, max_rows: int | None = None,
                columns: tuple[str, ...] = (), checkpoint: bool = True) -> Path:
    """Copy what a report reads of ``run_dir`` to ``dest``: the training log's
    :data:`COLUMNS`, its diagnostics (:func:`diagnostic_columns`) and ``columns`` (a study's
    figures'), and with ``checkpoint`` its latest checkpoint (:data:`CHECKPOINT`).
    ``max_rows`` thins the training log
    (evenly, the last row kept) where the report reads no per-update episode counts from it;
    the success ratio needs every row."""
    dest.mkdir(parents=True, exist_ok=True)
    for name in KEPT:
        src = run_dir / name
        if src.is_file():
            (dest / name).parent.mkdir(parents=True, exist_ok=True)
            atomic_write(dest / name, lambda tmp, src=src: shutil.copyfile(src, tmp))
    with open(run_dir / "metrics.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    header = list(rows[0]) if rows else []
    cols = [c for c in dict.fromkeys((*COLUMNS, *columns, *diagnostic_columns(header))) if c in header]
    if max_rows is not None and len(rows) > max_rows:
        every = math.ceil(len(rows) / max_rows)
        rows = rows[::every] + ([rows[-1]] if (len(rows) - 1) % every else [])

    def write(tmp: str) -> None:
        with open(tmp, "w", newline="") as out:
            w = csv.DictWriter(out, fieldnames=cols, extrasaction="ignore")
            w.writeheader()
            w.writerows({c: _short(r.get(c, "")) for c in cols} for r in rows)

    atomic_write(dest / "metrics.csv", write)
    latest = run_dir / "checkpoints" / "latest.pt"
    kept_checkpoint = checkpoint and latest.is_file()
    if kept_checkpoint:
        atomic_write(dest / CHECKPOINT, lambda tmp: shutil.copyfile(latest, tmp))
    atomic_write_text(dest / MARK, json.dumps({
        "step": int(step), "training_s": training_time(run_dir),
        "archived": time.strftime("%Y-%m-%d %H:%M:%S"),
        "checkpoint": kept_checkpoint}, indent=1) + "\n")
    if not kept_checkpoint:  # the part-way one archived before, now stale (after the mark says so)
        (dest / CHECKPOINT).unlink(missing_ok=True)
    return dest


def restore_run(dest: Path, run_dir: Path) -> int | None:
    """Lay an archived run's checkpoint and logs out as ``run_dir``, so that a sweep on a
    fresh machine resumes it from its archived step instead of step 0. Returns that step,
    or None where the archive keeps no checkpoint. Whatever ``run_dir`` held is replaced:
    call it only where the archive got further."""
    mark = archived(dest)
    if mark is None or not mark.get("checkpoint") or not (dest / CHECKPOINT).is_file():
        return None
    if run_dir.exists():
        shutil.rmtree(run_dir)
    (run_dir / "checkpoints").mkdir(parents=True)
    for name in (*KEPT, "metrics.csv"):
        src = dest / name
        if src.is_file():
            (run_dir / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(src, run_dir / name)
    step = int(mark["step"])
    shutil.copyfile(dest / CHECKPOINT, step_path(run_dir / "checkpoints", step))
    shutil.copyfile(dest / CHECKPOINT, run_dir / "checkpoints" / "latest.pt")
    return step


def archive_progress(run_dir: Path, dest: Path, step: int, max_rows: int | None = None,
                     columns: tuple[str, ...] = ()) -> bool:
    """Archive a run part-way, at one of its checkpoints, unless ``dest`` already holds a copy
    that got as far: a run started again on a fresh machine must not replace the longer
    curve the archive kept from the machine before, until it has passed it."""
    mark = archived(dest)
    if mark is not None and mark["step"] >= step:
        return False
    archive_run(run_dir, dest, step, max_rows=max_rows, columns=columns)
    return True


def _short(value: str) -> str:
    """Six significant digits: what a page shows, in a third of the bytes."""
    try:
        number = float(value)
    except ValueError:
        return value
    return value if number.is_integer() and "e" not in value.lower() else f"{number:.6g}"


def archived(dest: Path) -> dict | None:
    """The mark of an archived run (its last step and training time), or None."""
    try:
        return json.loads((dest / MARK).read_text())
    except (OSError, ValueError):
        return None


def seed_dirs(base: Path, roots: list[Path]) -> list[tuple[int, Path]]:
    """``(seed, directory)`` for every seed of one cell found under any of ``roots`` (each
    holding ``<base>/seed_<k>``): per seed, the copy that got furthest, a live run before an
    archived one of as many steps."""
    best: dict[int, tuple[int, int, Path]] = {}
    for rank, root in enumerate(roots):
        for d in (root / base).glob("seed_*"):
            tail = d.name.removeprefix("seed_")
            if not tail.isdigit() or not (d / "metrics.csv").is_file():
                continue
            mark = archived(d)
            step = mark["step"] if mark is not None else run_progress(d)
            key = (step, -rank)
            if int(tail) not in best or key > best[int(tail)][:2]:
                best[int(tail)] = (step, -rank, d)
    return [(seed, best[seed][2]) for seed in sorted(best)]
