"""Policy collapses in a run's metrics.csv, and the update that opened each.

A collapse is the policy's entropy (``loss/ent``) falling under ``--low`` within ``--window``
logged updates of being above ``--high``; it lasts until the entropy is back above ``--high``.
For each, the largest gradient norm (``<algo>/grad_norm``) of the updates just before it is
shown against the run's median: the question is whether one outsized update did it (issue 42,
the shared-encoder run). Archived metrics that dropped the gradient norm still give the
collapses.

    python benchmarks/diagnoses/policy_collapse.py RUN_DIR_OR_METRICS_CSV [...]
"""

from __future__ import annotations

import argparse
import csv
import math
import statistics
from dataclasses import dataclass
from pathlib import Path


@dataclass
class Collapse:
    step: int  # first logged update under ``low``
    entropy_before: float  # highest entropy over the window before it
    entropy_min: float
    steps_under_high: int  # from ``step`` until the entropy is back above ``high``
    spike_step: int | None = None  # the update with the largest gradient norm before it
    spike_norm: float = math.nan
    spike_ratio: float = math.nan  # that norm over the run's median


def _float(value: str | None) -> float:
    try:
        return float(value) if value not in (None, "") else math.nan
    except ValueError:
        return math.nan


def read(path: Path) -> list[dict[str, str]]:
    """The rows of a run's ``metrics.csv`` (``path`` may be the run directory)."""
    path = path / "metrics.csv" if path.is_dir() else path
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def find_collapses(rows: list[dict[str, str]], low: float = 0.05, high: float = 0.5,
                   window: int = 20) -> tuple[list[Collapse], float]:
    """The collapses of ``rows`` and the run's median gradient norm (nan if not logged)."""
    rows = [r for r in rows if math.isfinite(_float(r.get("loss/ent")))]
    grad_key = next((k for k in (rows[0] if rows else {}) if k.endswith("/grad_norm")), None)
    ent = [_float(r["loss/ent"]) for r in rows]
    steps = [int(float(r["step"])) for r in rows]
    grads = [_float(r.get(grad_key)) if grad_key else math.nan for r in rows]
    finite = [g for g in grads if math.isfinite(g)]
    median = statistics.median(finite) if finite else math.nan
    out: list[Collapse] = []
    i = 1
    while i < len(rows):
        before = ent[max(0, i - window):i]
        if ent[i] < low and max(before) > high:
            end = i
            while end < len(rows) and ent[end] < high:
                end += 1
            c = Collapse(steps[i], max(before), min(ent[i:end + 1]),
                         steps[min(end, len(rows) - 1)] - steps[i])
            span = [j for j in range(max(0, i - window), i + 1) if math.isfinite(grads[j])]
            if span:
                j = max(span, key=lambda k: grads[k])
                c.spike_step, c.spike_norm = steps[j], grads[j]
                c.spike_ratio = grads[j] / median if median > 0 else math.nan
            out.append(c)
            i = end + 1
        else:
            i += 1
    return out, median


def describe(name: str, collapses: list[Collapse], median: float) -> str:
    norm = f"median gradient norm {median:.3g}" if math.isfinite(median) else "no gradient norm logged"
    lines = [f"{name}: {len(collapses)} collapse(s); {norm}"]
    for c in collapses:
        line = (f"  at {c.step:,}: entropy {c.entropy_before:.3g} -> {c.entropy_min:.2g}, "
                f"{c.steps_under_high:,} steps under the high mark")
        if c.spike_step is not None:
            line += (f"; largest gradient norm before it {c.spike_norm:.3g} "
                     f"({c.spike_ratio:.0f}x the median) at {c.spike_step:,}")
        lines.append(line)
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("runs", nargs="+", type=Path, help="run directories or metrics.csv files")
    p.add_argument("--low", type=float, default=0.05, help="entropy under this: collapsed")
    p.add_argument("--high", type=float, default=0.5, help="entropy above this: spread out")
    p.add_argument("--window", type=int, default=20, help="logged updates looked back over")
    args = p.parse_args(argv)
    for run in args.runs:
        found, median = find_collapses(read(run), args.low, args.high, args.window)
        print(describe(str(run), found, median))


if __name__ == "__main__":
    main()
