"""benchmarks/peers.py end to end at a tiny budget: both modes, the CleanRL-style pair and the
limit (Stable-Baselines3 and rllte are not in the dev install, so their rows are skipped)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parent.parent / "benchmarks"


@pytest.fixture()
def peers(monkeypatch):
    monkeypatch.syspath_prepend(str(BENCH))
    import peers as module

    yield module
    for name in ("peers", "cleanrl_rnd"):
        sys.modules.pop(name, None)


def test_peers_runs_both_modes_and_reports_ratios_and_the_limit(peers, tmp_path, monkeypatch):
    monkeypatch.setattr(peers, "sb3_available", lambda: False)
    out = tmp_path / "peers.json"
    rc = peers.main(["--cases", "symbolic:mlp", "--modes", "same", "fast", "--steps", "2048",
                     "--rounds", "2", "--rllte-venv", str(tmp_path / "no-venv"), "--json", str(out)])
    assert rc == 0
    res = json.loads(out.read_text())
    pairs = {(p["mode"], p["what"]): p for p in res["pairs"]}
    assert set(pairs) == {("same", "PPO"), ("same", "PPO + RND"), ("fast", "PPO"), ("fast", "PPO + RND")}
    for mode in ("same", "fast"):
        rnd = pairs[(mode, "PPO + RND")]
        assert rnd["ratio"] == pytest.approx(rnd["explab"]["steps_per_s"] / rnd["peer"]["steps_per_s"])
        assert rnd["peer"]["envs"] == ("Gymnasium" if mode == "same" else "envpool")
        assert pairs[(mode, "PPO")]["peer"] is None  # no SB3 here
    assert pairs[("fast", "PPO")]["explab"]["envs"] == "envpool"
    assert pairs[("same", "PPO")]["explab"]["threads"] == 1
    for row in res["limits"]:
        assert 0 < row["env_us"] and 0 < row["net_us"]
        assert row["bound_steps_per_s"] == pytest.approx(1e6 / (row["env_us"] + row["net_us"]))
        assert 0.1 < row["explab_fraction"] < 3.0  # a fraction of a bound, allowing for noise


def test_peers_rejects_a_bad_case(peers, capsys):
    with pytest.raises(SystemExit):
        peers.parse_args(["--cases", "symbolic:pixel_cnn"])
    assert "pixel_cnn needs pixels" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        peers.parse_args(["--cases", "voxels:mlp"])
