"""Metrics to CSV and TensorBoard. CSV rows are appended and flushed; on resume the file is
rewritten atomically to the rows up to the checkpoint's step, so an interrupted run's metrics
read as if it had never stopped."""

from __future__ import annotations

import csv
import io
import math
import re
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


def _float(text: str) -> float:
    return float(text) if text != "" else math.nan


def _records(path: Path) -> tuple[str, list[str], list[tuple[str, list[str]]]]:
    """The header's text, its fields, and each complete data row as (its exact text, its
    cells). A row is complete when it ends in a newline, has one cell per field and every cell
    is a number or empty; anything else is a line cut short by a crash and is left out."""
    if not path.is_file():
        return "", [], []
    with open(path, newline="") as fh:
        lines = re.findall(r"[^\n]*\n|[^\n]+$", fh.read())  # split at \n only, endings kept
    records: list[tuple[str, list[str]]] = []
    reader, done = csv.reader(lines), 0
    try:
        for cells in reader:
            records.append(("".join(lines[done : reader.line_num]), cells))
            done = reader.line_num
    except csv.Error:
        pass  # an unreadable tail: what came before it stands
    if not records or not records[0][0].endswith("\n"):
        return "", [], []
    (header_text, fields), rows = records[0], []
    for text, cells in records[1:]:
        if not text.endswith("\n") or len(cells) != len(fields):
            continue
        try:
            [_float(c) for c in cells]
        except ValueError:
            continue
        rows.append((text, cells))
    return header_text, fields, rows


class CSVLog:
    """One CSV file of metric rows. On resume it is cut back to the rows up to the resume step,
    each kept row written back with its exact original text (so ``2048`` stays ``2048``)."""

    def __init__(self, path: str | Path, resume_step: int | None) -> None:
        self.path = Path(path)
        self.fields: list[str] = []
        kept: list[str] = []
        header = ""
        if resume_step is not None:
            header, fields, rows = _records(self.path)
            if "step" in fields:
                at = fields.index("step")
                kept = [text for text, cells in rows if _float(cells[at]) <= resume_step]
            if kept:
                self.fields = fields
        if kept:
            atomic_write_text(self.path, header + "".join(kept))
        elif self.path.exists():
            self.path.unlink()

    def _rewrite(self, rows: list[list[str]], last: dict[str, Any]) -> None:
        buf = io.StringIO()
        writer = csv.writer(buf)
        writer.writerow(self.fields)
        pad = [""] * len(self.fields)
        for cells in rows:
            writer.writerow([*cells, *pad[len(cells):]])
        csv.DictWriter(buf, fieldnames=self.fields, restval="").writerow(last)
        atomic_write_text(self.path, buf.getvalue())

    def write(self, row: dict[str, Any]) -> None:
        new = [k for k in row if k not in self.fields]
        if new:
            # New columns go last; earlier rows keep their cells as text, padded with empties.
            _, _, old = _records(self.path)
            self.fields += new
            self._rewrite([cells for _, cells in old], row)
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


class ProgressBar:
    """The terminal's progress bar of a run (tqdm): steps, the last logged speed, the last
    evaluation's return and success, and the share of the time spent evaluating."""

    def __init__(self, total: int, initial: int, name: str | None, position: int = 0) -> None:
        from tqdm.auto import tqdm  # a terminal's concern: imported only where a bar is shown

        self.bar = tqdm(total=total, initial=initial, unit="step", unit_scale=True, desc=name,
                        dynamic_ncols=True, position=position)

    def update(self, steps: int, sps: float, last_eval: dict[str, float],
               eval_share: float = math.nan) -> None:
        self.bar.update(steps)
        post = {"sps": f"{sps:.0f}"}
        if last_eval:
            post["eval_return"] = f"{last_eval['eval/return']:.3f}"
            if "eval/success" in last_eval:
                post["success"] = f"{last_eval['eval/success']:.2f}"
        if math.isfinite(eval_share):  # the wall time evaluation took so far
            post["in_eval"] = f"{eval_share:.0%}"
        self.bar.set_postfix(post, refresh=False)

    def close(self) -> None:
        self.bar.close()
