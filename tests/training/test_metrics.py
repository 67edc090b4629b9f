"""Metric CSVs: cut back on resume with the kept rows' text untouched."""

from __future__ import annotations

import math

from explab.training.metrics import CSVLog, read_csv


def _write(path, rows) -> None:
    log = CSVLog(path, resume_step=None)
    for row in rows:
        log.write(row)


ROWS = [
    {"step": 1024, "train/return": 3, "loss": 0.125, "count": 7},
    {"step": 2048, "train/return": -1, "loss": 1e-07, "count": 0},
    {"step": 3072, "train/return": 10, "loss": 2.5, "count": 123456789012},
    {"step": 4096, "train/return": 0, "loss": 0.3333333333333333, "count": 5},
]


def test_resume_keeps_the_text_of_kept_rows(tmp_path):
    path = tmp_path / "metrics.csv"
    _write(path, ROWS)
    before = path.read_bytes()
    lines = before.splitlines(keepends=True)
    assert b"2048," in lines[2]  # an integer step is written as one

    CSVLog(path, resume_step=2048)
    assert path.read_bytes() == b"".join(lines[:3])  # header + the two rows up to 2048, byte for byte

    log = CSVLog(path, resume_step=2048)
    log.write(ROWS[2])
    assert path.read_bytes() == b"".join(lines[:4])


def test_resume_between_steps_and_past_the_end(tmp_path):
    path = tmp_path / "metrics.csv"
    _write(path, ROWS)
    text = path.read_bytes()
    CSVLog(path, resume_step=10_000)
    assert path.read_bytes() == text
    CSVLog(path, resume_step=3000)
    assert [r["step"] for r in read_csv(path)] == [1024, 2048]
    CSVLog(path, resume_step=5)
    assert not path.exists()


def test_resume_drops_a_row_cut_short(tmp_path):
    path = tmp_path / "metrics.csv"
    _write(path, ROWS[:2])
    good = path.read_bytes()
    with open(path, "ab") as fh:
        fh.write(b"3072,10,2.")  # a crash in the middle of writing a row (no newline)
    CSVLog(path, resume_step=4096)
    assert path.read_bytes() == good
    with open(path, "ab") as fh:
        fh.write(b"3072,10\r\n")  # a row with cells missing
    CSVLog(path, resume_step=4096)
    assert path.read_bytes() == good


def test_new_columns_keep_earlier_cells_as_text(tmp_path):
    path = tmp_path / "metrics.csv"
    log = CSVLog(path, resume_step=None)
    log.write({"step": 128, "a": 1})
    log.write({"step": 256, "a": 2, "b": 0.5})
    assert path.read_text().splitlines() == ["step,a,b", "128,1,", "256,2,0.5"]
    rows = read_csv(path)
    assert rows[1] == {"step": 256.0, "a": 2.0, "b": 0.5} and math.isnan(rows[0]["b"])
