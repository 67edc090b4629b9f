"""Metrics to CSV and TensorBoard. CSV rows are appended and flushed; on resume the file is
rewritten atomically to the rows up to the checkpoint's step, so an interrupted run's metrics
read as if it had never stopped."""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path
from typing import Any

from explab.core.atomic import atomic_write_text


def read_csv(path: str | Path) -> list[dict[str, float]]:
    path = Path(path)
    if not path.is_file():
        return []
    rows = []
    with open(path, newline="") as fh:
        reader = csv.DictReader(fh)
        for row in reader:
            try:
                rows.append({k: float(v) if v not in ("", None) else math.nan for k, v in row.items()})
            except (TypeError, ValueError):
                continue  # a line cut short by a crash
    return rows


class CSVLog:
    def __init__(self, path: str | Path, resume_step: int | None) -> None:
        self.path = Path(path)
        self.fields: list[str] = []
        rows: list[dict[str, float]] = []
        if resume_step is not None:
            rows = [r for r in read_csv(self.path) if r.get("step", math.inf) <= resume_step]
        elif self.path.exists():
            self.path.unlink()
        if rows:
            self.fields = list(rows[0].keys())
            self._rewrite(rows)
        elif self.path.exists():
            self.path.unlink()

    def _rewrite(self, rows: list[dict[str, Any]]) -> None:
        buf = io.StringIO()
        writer = csv.DictWriter(buf, fieldnames=self.fields, restval="")
        writer.writeheader()
        for row in rows:
            writer.writerow(row)
        atomic_write_text(self.path, buf.getvalue())

    def write(self, row: dict[str, Any]) -> None:
        new = [k for k in row if k not in self.fields]
        if new:
            old = read_csv(self.path)
            self.fields += new
            self._rewrite([*old, row])
            return
        with open(self.path, "a", newline="") as fh:
            csv.DictWriter(fh, fieldnames=self.fields, restval="").writerow(row)
            fh.flush()


class MetricsLogger:
    """``train`` rows go to metrics.csv, ``eval`` rows to eval.csv; both to TensorBoard."""

    def __init__(self, run_dir: str | Path, resume_step: int | None, tensorboard: bool = True) -> None:
        run_dir = Path(run_dir)
        self.logs = {
            "train": CSVLog(run_dir / "metrics.csv", resume_step),
            "eval": CSVLog(run_dir / "eval.csv", resume_step),
        }
        self.tb = None
        if tensorboard:
            from torch.utils.tensorboard import SummaryWriter

            self.tb = SummaryWriter(
                str(run_dir / "tb"), purge_step=resume_step + 1 if resume_step is not None else None
            )

    def log(self, kind: str, step: int, values: dict[str, float]) -> None:
        self.logs[kind].write({"step": step, **values})
        if self.tb is not None:
            for key, value in values.items():
                self.tb.add_scalar(key if "/" in key else f"{kind}/{key}", value, step)

    def close(self) -> None:
        if self.tb is not None:
            self.tb.flush()
            self.tb.close()
