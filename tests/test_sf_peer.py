"""The pure-Python parts of benchmarks/peers/sample_factory_peer.py (no Sample Factory venv needed):
its parser of Sample Factory's "Fps is" log lines, the rates from them and from explab's
metrics rows, the commands it builds and the table it prints."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parent.parent / "benchmarks" / "peers"

LOG = """\
\x1b[36m[2026-12-22 04:10:55,854][15415] Fps is (10 sec: nan, 60 sec: nan, 300 sec: nan). \
Total num frames: 0. Throughput: 0: nan. Samples: 0. Policy #0 lag: (min: -1.0, avg: -1.0, \
max: -1.0)\x1b[0m
\x1b[36m[2026-12-22 04:11:02,997][15415] Fps is (10 sec: 573.4, 60 sec: 573.4, 300 sec: 573.4). \
Total num frames: 4096. Throughput: 0: 273.6. Samples: 1954. Policy #0 lag: (min: 0.0, avg: 0.0, \
max: 0.0)\x1b[0m
[2026-12-22 04:11:05,000][15416] some other line
\x1b[36m[2026-12-22 04:11:12,997][15415] Fps is (10 sec: 1228.8, 60 sec: 955.7, 300 sec: 955.7). \
Total num frames: 16384. Throughput: 0: 290.0. Samples: 4972. Policy #0 lag: (min: 0.0, avg: 0.9, \
max: 2.0)\x1b[0m
\x1b[36m[2026-12-22 04:11:22,997][15415] Fps is (10 sec: 1638.4, 60 sec: 1207.3, 300 sec: 1207.3). \
Total num frames: 32768. Throughput: 0: 311.5. Samples: 8956. Policy #0 lag: (min: 0.0, avg: 1.0, \
max: 2.0)\x1b[0m
\x1b[37m\x1b[1m[2026-12-22 04:12:01,295][15415] Collected {0: 90112}, FPS: 1271.9\x1b[0m
"""


@pytest.fixture()
def sfp(monkeypatch):
    monkeypatch.syspath_prepend(str(BENCH))
    import sample_factory_peer as module

    yield module
    sys.modules.pop("sample_factory_peer", None)


def test_parses_fps_lines_and_ignores_the_rest(sfp):
    recs = sfp.parse_fps_log(LOG)
    assert [r.frames for r in recs] == [0, 4096, 16384, 32768]
    assert [r.samples for r in recs] == [0, 1954, 4972, 8956]
    assert recs[2].fps == {10: 1228.8, 60: 955.7, 300: 955.7}
    assert recs[0].fps[10] != recs[0].fps[10]  # nan
    assert recs[3].t - recs[1].t == pytest.approx(20.0)
    assert sfp.training_seconds(recs) == pytest.approx(20.0)
    assert sfp.parse_fps_line("[2026-12-22 04:12:01,295][1] Collected {0: 90112}") is None


def test_sf_rate_divides_frames_by_frameskip_after_the_warmup(sfp):
    recs = sfp.parse_fps_log(LOG)
    rate = sfp.sf_rate(recs, warmup=5.0)  # window: 04:11:12.997 .. 04:11:22.997
    assert rate.seconds == pytest.approx(10.0)
    assert rate.steps_per_s == pytest.approx((32768 - 16384) / 10.0 / 4)
    assert rate.check_per_s == pytest.approx((8956 - 4972) / 10.0)
    assert sfp.sf_rate(recs, warmup=0.0).seconds == pytest.approx(20.0)
    assert sfp.sf_rate(recs, warmup=30.0) is None  # no line that late
    assert sfp.sf_rate(recs[:1], warmup=0.0) is None  # never trained


def test_explab_rate_is_the_median_after_the_first_row(sfp):
    rows = [{"step": str(320 * i), "train/steps_per_s": str(v)}
            for i, v in enumerate([50.0, 900.0, 1000.0, 1100.0, 10.0, 1050.0], 1)]
    polls = [(100.0 + i, 320 * i) for i in range(1, 13)]
    rate = sfp.explab_rate(rows, polls, warmup=2.0)
    assert rate.steps_per_s == pytest.approx(1000.0)  # median of the last five
    assert rate.check_per_s == pytest.approx(320.0)
    assert rate.seconds == pytest.approx(9.0)
    assert sfp.explab_rate(rows[:1], polls, warmup=0.0) is None


def test_commands(sfp, tmp_path):
    py = tmp_path / "bin" / "python"
    shipped = sfp.sf_command(py, "sf-shipped", tmp_path / "td", "x", 300)
    assert shipped[:3] == [str(py), "-m", "sf_examples.vizdoom.train_vizdoom"]
    for arg in ("--env=doom_my_way_home", "--algo=APPO", "--use_rnn=True", "--num_workers=2",
                "--num_envs_per_worker=4", "--device=cpu", "--wide_aspect_ratio=False",
                f"--train_dir={tmp_path / 'td'}", "--experiment=x", "--train_for_seconds=300"):
        assert arg in shipped
    assert not any(a.startswith("--res_") for a in shipped)
    matched = sfp.sf_command(py, "sf-matched", tmp_path / "td", "x", 300)
    assert matched[:len(shipped)] == shipped
    # a list option: its value follows as its own argument, and nothing comes after it
    assert matched[len(shipped):] == ["--res_w=42", "--res_h=42", "--rnn_size=256",
                                      "--encoder_conv_mlp_layers", "256"]
    with pytest.raises(ValueError):
        sfp.sf_command(py, "explab", tmp_path, "x", 1)
    ex = sfp.explab_command(Path("explab"), tmp_path / "run")
    assert ex[:5] == ["explab", "train", "vizdoom-a2c", "--run-dir", str(tmp_path / "run")]
    assert "env.id=vizdoom:MyWayHome-Dense" in ex and "eval.every_steps=0" in ex
    assert "precision=bf16" not in ex
    # issue 42's explab rows: SGEM and RND beside A2C, each in fp32 and bf16
    assert {"explab-bf16", "explab-sgem", "explab-sgem-bf16", "explab-rnd", "explab-rnd-bf16"} <= set(sfp.CASES)
    sg = sfp.explab_command(Path("explab"), tmp_path / "run", case="explab-sgem-bf16")
    assert sg[2] == "vizdoom-sgem" and sg[-1] == "precision=bf16"
    assert sfp.explab_command(Path("explab"), tmp_path / "run", case="explab-rnd")[2] == "vizdoom-rnd"


def test_requirements_pin_torch_numpy_and_gymnasium(sfp):
    reqs, constraints = sfp.sf_requirements("2.13.0+cpu", "1.3.2")
    assert "sample-factory==2.1.1" in reqs and "vizdoom==1.3.2" in reqs
    assert "torch==2.13.0+cpu" in reqs
    assert constraints.split() == ["torch==2.13.0+cpu", "numpy<2", "gymnasium<1.0"]


def test_table_has_both_ratios(sfp):
    rate = sfp.Rate
    table = sfp.markdown_table({"sf-shipped": [rate(400.0, 390.0, 150.0)],
                                "sf-matched": [rate(1000.0, 990.0, 150.0),
                                               rate(900.0, 910.0, 150.0)],
                                "explab": [rate(1200.0, 1150.0, 150.0)]})
    lines = table.splitlines()
    assert len(lines) == 5
    shipped, matched, ex = lines[2:]
    assert "128x72x3" in shipped and "| 1,600 |" in shipped and shipped.endswith("| 3.00 |")
    assert "950 (1,000, 900)" in matched and matched.endswith("| 1.26 |")
    assert "42x42x1" in ex and ex.endswith("| 1.00 |")
