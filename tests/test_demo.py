"""run_demo at a tiny budget: each invocation's runs are kept apart, nothing is deleted
unless asked, and the demo's own names cannot be overridden."""

from __future__ import annotations

from pathlib import Path

import pytest
from conftest import tiny_overrides

import explab.analysis
from explab.analysis import group_runs
from explab.demo import DEMO_PRESETS, run_demo
from explab.errors import ExplabError
from explab.training.metrics import read_csv


def tiny(tmp_path: Path) -> list[str]:
    """The test budget for both presets: their own env, 256 steps, one evaluation at the end."""
    keep = [o for o in tiny_overrides(tmp_path) if not o.startswith(("run_root=", "env.id="))]
    return [*keep, "total_steps=256"]


def fake_earlier_demo(root: Path, seed: int) -> dict[str, bytes]:
    """Run directories an earlier demo left: eval rows at steps no tiny run reaches (so an
    average with them would fail), and a file of the user's. Returns their contents."""
    for name in DEMO_PRESETS:
        seed_dir = root / name / f"seed_{seed}"
        seed_dir.mkdir(parents=True)
        (seed_dir / "eval.csv").write_text("step,eval/return,eval/success\n"
                                           "900000,0.7,1.0\n1000000,0.8,1.0\n")
        (seed_dir / "notes.txt").write_text("mine")
    return snapshot(root)


def snapshot(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def test_invocations_are_kept_apart_and_a_rerun_is_refused(tmp_path, capsys, monkeypatch):
    root, out = tmp_path / "demo", tmp_path / "plots"
    earlier = fake_earlier_demo(root, seed=0)

    # the same seed again: refused before anything trains, naming both folders and the ways on
    with pytest.raises(ExplabError) as err:
        run_demo(run_root=str(root), out_dir=out, overrides=tiny(tmp_path))
    msg = str(err.value)
    for name in DEMO_PRESETS:
        assert str(root / name / "seed_0") in msg
    assert "run_root=" in msg and "seed=" in msg and "fresh" in msg
    assert snapshot(root) == earlier and not out.exists()

    # another seed trains next to them; its figures are drawn from its own seed dirs only
    plotted: list[list[Path]] = []
    real_plot_curves = explab.analysis.plot_curves

    def spy(run_dirs, *args, **kwargs):
        plotted.append(list(run_dirs))
        return real_plot_curves(run_dirs, *args, **kwargs)

    monkeypatch.setattr(explab.analysis, "plot_curves", spy)
    results = run_demo(run_root=str(root), out_dir=out, overrides=[*tiny(tmp_path), "seed=1"])
    assert set(results) == set(DEMO_PRESETS)
    mine = [root / name / "seed_1" for name in DEMO_PRESETS]
    assert plotted == [mine, mine]
    assert group_runs(mine) == {name: [root / name / "seed_1"] for name in DEMO_PRESETS}
    for name in DEMO_PRESETS:
        assert [r["step"] for r in read_csv(root / name / "seed_1" / "eval.csv")] == [256]
        assert (out / f"{name}_first_visits.png").stat().st_size > 1000
    assert {k: v for k, v in snapshot(root).items() if "seed_0" in k} == earlier
    assert "seed 1" in capsys.readouterr().out

    # and that seed once more (the seed= override this time): refused, nothing deleted
    before = snapshot(root)
    with pytest.raises(ExplabError, match="already exist.*seed_1"):
        run_demo(run_root=str(root), out_dir=out, overrides=[*tiny(tmp_path), "seed=1"])
    assert snapshot(root) == before


def test_fresh_deletes_the_earlier_runs_and_says_so(tmp_path, capsys):
    root = tmp_path / "demo"
    out = root / "plots"  # out_dir=None: under the run_root actually used
    fake_earlier_demo(root, seed=0)
    fake_earlier_demo(root, seed=2)
    kept = {k: v for k, v in snapshot(root).items() if "seed_2" in k}
    run_demo(run_root="ignored", out_dir=None, overrides=[*tiny(tmp_path), f"run_root={root}"],
             fresh=True)
    printed = capsys.readouterr().out
    for name in DEMO_PRESETS:
        seed_dir = root / name / "seed_0"
        assert f"deleting the earlier run '{seed_dir}'" in printed
        assert not (seed_dir / "notes.txt").exists()
        assert [r["step"] for r in read_csv(seed_dir / "eval.csv")] == [256]
    assert {k: v for k, v in snapshot(root).items() if "seed_2" in k} == kept  # other seeds stay
    assert str(out / "demo_eval_return.png") in printed


@pytest.mark.parametrize("item", ["name=same", " name =x"])
def test_name_override_is_refused(tmp_path, item):
    root = tmp_path / "demo"
    with pytest.raises(ExplabError, match="names its two runs itself.*run_root="):
        run_demo(run_root=str(root), out_dir=tmp_path / "plots", overrides=[*tiny(tmp_path), item])
    assert not root.exists() and not (tmp_path / "plots").exists()

