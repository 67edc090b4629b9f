"""Exact resume: an interrupted and resumed run equals an unbroken one, bit for bit."""

from __future__ import annotations

import math
import os
import signal

import pytest
import torch

from explab.config import build_config
from explab.errors import CheckpointError, ExplabError
from explab.training import Trainer
from explab.training.checkpoint import load_checkpoint
from explab.training.metrics import read_csv
from explab.training.trainer import CHECKPOINT

SCHEDULE = (
    "total_steps=768",  # 6 updates of 4 envs x 32 steps
    "eval.every_steps=256",
    "eval.episodes=4",
    "checkpoint_every_steps=256",
    "env.max_episode_steps=20",
)
VARIANTS = {
    "ff_rnd": ("intrinsic.method=rnd", "intrinsic.int_coef=0.5"),
    "lstm": ("model.core=lstm", "ppo.num_minibatches=2"),
}


def rows_equal(a: dict[str, float], b: dict[str, float], ignore: tuple[str, ...] = ()) -> bool:
    """CSV rows equal key by key, an empty cell (NaN) equal to an empty cell."""
    for k in (set(a) | set(b)) - set(ignore):
        x, y = a.get(k, math.nan), b.get(k, math.nan)
        if not (x == y or (math.isnan(x) and math.isnan(y))):
            return False
    return True


def _params(tr: Trainer) -> dict[str, torch.Tensor]:
    return {k: v.detach().clone() for k, v in tr.policy.state_dict().items()}


@pytest.mark.parametrize("variant", list(VARIANTS))
def test_interrupted_run_resumes_exactly(tmp_path, overrides, variant):
    extra = (*SCHEDULE, *VARIANTS[variant])
    cfg = build_config(overrides=overrides(*extra))

    full = Trainer(cfg, run_dir=tmp_path / "full")
    try:
        full.train()
        p_full = _params(full)
        assert full.global_step == 768 and full.update_idx == 6
    finally:
        full.close()

    split_dir = tmp_path / "split"
    first = Trainer(cfg, run_dir=split_dir)
    try:
        first.train(stop_at_step=3 * 128)
        assert first.global_step == 384 and first.update_idx == 3
        p_stop = _params(first)
    finally:
        first.close()
    assert load_checkpoint(split_dir / CHECKPOINT)["global_step"] == 384

    resumed = Trainer(cfg, run_dir=split_dir, resume=True)
    try:
        assert resumed.global_step == 384 and resumed.update_idx == 3
        assert all(torch.equal(p_stop[k], v) for k, v in _params(resumed).items())
        resumed.train()
        p_res = _params(resumed)
    finally:
        resumed.close()

    assert p_full.keys() == p_res.keys()
    for k in p_full:
        assert torch.equal(p_full[k], p_res[k]), k
    # Training moved the weights after the interruption (so equality is not trivial).
    assert any(not torch.equal(p_stop[k], p_full[k]) for k in p_full)

    for name, n_rows in (("metrics.csv", 6), ("eval.csv", 3)):
        a = read_csv(tmp_path / "full" / name)
        b = read_csv(split_dir / name)
        assert len(a) == len(b) == n_rows, name
        assert [r["step"] for r in a] == [r["step"] for r in b]
        for ra, rb in zip(a, b):
            assert rows_equal(ra, rb, ignore=("train/steps_per_s",)), (name, ra, rb)
    if variant == "ff_rnd":
        assert "rnd/loss" in read_csv(split_dir / "metrics.csv")[0]

    ck_full = load_checkpoint(tmp_path / "full" / CHECKPOINT)
    ck_res = load_checkpoint(split_dir / CHECKPOINT)
    assert ck_full["global_step"] == ck_res["global_step"] == 768
    assert (ck_full["visits"]["counts"] == ck_res["visits"]["counts"]).all()
    assert (ck_full["visits"]["first_visit"] == ck_res["visits"]["first_visit"]).all()


def test_keyboard_interrupt_mid_rollout_resumes_exactly(tmp_path, overrides):
    """Ctrl-C in the middle of a rollout, then --resume, must equal the unbroken run (the
    trainer's contract: "as an interruption would" stop, at an update boundary)."""
    cfg = build_config(overrides=overrides("total_steps=768", "env.max_episode_steps=20"))
    full = Trainer(cfg, run_dir=tmp_path / "full")
    try:
        full.train()
        p_full = _params(full)
    finally:
        full.close()

    split_dir = tmp_path / "split"
    first = Trainer(cfg, run_dir=split_dir)
    step, calls = first.envs.step, [0]

    def interrupted_step(actions):
        calls[0] += 1
        if calls[0] == 3 * 32 + 11:  # a real Ctrl-C at step 11 of the 4th rollout
            os.kill(os.getpid(), signal.SIGINT)
        return step(actions)

    first.envs.step = interrupted_step
    try:
        with pytest.raises(KeyboardInterrupt):
            first.train()
    finally:
        first.close()

    resumed = Trainer(cfg, run_dir=split_dir, resume=True)
    try:
        resumed.train()
        p_res = _params(resumed)
        assert resumed.global_step == 768
    finally:
        resumed.close()
    assert [r["step"] for r in read_csv(split_dir / "metrics.csv")] == [
        128 * k for k in range(1, 7)
    ]
    for k in p_full:
        assert torch.equal(p_full[k], p_res[k]), k


def _trained(cfg, run_dir) -> None:
    tr = Trainer(cfg, run_dir=run_dir)
    try:
        tr.train()
    finally:
        tr.close()


def _truncate(path) -> None:
    """Damage ``path`` in place, as a disk fault or a bad copy would (the inode kept)."""
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def test_corrupt_checkpoint_gives_checkpoint_error(tmp_path, overrides):
    cfg = build_config(overrides=overrides("total_steps=256", "ppo.epochs=1"))
    run_dir = tmp_path / "run"
    _trained(cfg, run_dir)
    path = run_dir / CHECKPOINT
    for ck in path.parent.glob("*.pt"):
        _truncate(ck)
    with pytest.raises(CheckpointError) as info:
        Trainer(cfg, run_dir=run_dir, resume=True)
    assert "corrupt" in str(info.value)
    assert str(path) in str(info.value)


def test_a_damaged_latest_leaves_its_step_file_to_resume_from(tmp_path, overrides, capsys):
    """latest.pt and the step file are two files, not one linked twice: a run with a single
    checkpoint still resumes when latest.pt is truncated, and its archive still loads."""
    import shutil

    from explab.study.archive import archive_run

    cfg = build_config(overrides=overrides("total_steps=256", "ppo.epochs=1"))
    run_dir = tmp_path / "run"
    _trained(cfg, run_dir)
    ckdir = (run_dir / CHECKPOINT).parent
    step_file = ckdir / "step_000000000256.pt"
    assert sorted(p.name for p in ckdir.glob("step_*.pt")) == [step_file.name]
    assert os.stat(step_file).st_nlink == 1 and not os.path.samefile(step_file, run_dir / CHECKPOINT)
    archived = archive_run(run_dir, tmp_path / "archive", 256)
    shutil.copytree(run_dir, tmp_path / "copy")
    _truncate(run_dir / CHECKPOINT)
    capsys.readouterr()
    resumed = Trainer(cfg, run_dir=run_dir, resume=True)
    try:
        assert resumed.global_step == 256
    finally:
        resumed.close()
    said = ("is corrupt or truncated (RuntimeError: PytorchStreamReader failed reading zip archive: "
            f"failed finding central directory): loaded '{step_file}' (step 256) instead")
    printed = capsys.readouterr()
    assert printed.err == "" and [ln for ln in printed.out.splitlines() if "corrupt" in ln] == [
        f"explab: checkpoint '{run_dir / CHECKPOINT}' {said}"]
    assert said in (run_dir / "log.txt").read_text()  # the run's log keeps it too
    from explab.training.checkpoint import ARCHIVED_NAME

    assert load_checkpoint(archived / ARCHIVED_NAME)["global_step"] == 256
    assert load_checkpoint(tmp_path / "copy" / CHECKPOINT)["global_step"] == 256


def test_a_hard_linked_latest_of_an_earlier_explab_is_named_not_counted(tmp_path):
    """Runs written before latest.pt was its own file: the step file it is linked to is the
    same damaged file, and the error says so instead of counting it as another checkpoint."""
    from explab.training.checkpoint import save_checkpoint

    ckdir = tmp_path / "checkpoints"
    save_checkpoint(ckdir / "latest.pt", _payload(128))
    (ckdir / "latest.pt").unlink()
    os.link(ckdir / "step_000000000128.pt", ckdir / "latest.pt")
    _truncate(ckdir / "latest.pt")
    with pytest.raises(CheckpointError) as info:
        load_checkpoint(ckdir / "latest.pt")
    message = str(info.value)
    assert "corrupt" in message and "older checkpoint" not in message and "step checkpoint" not in message
    assert "'step_000000000128.pt' is the same file (a hard link" in message


def test_missing_checkpoint_on_resume(tmp_path, overrides):
    cfg = build_config(overrides=overrides())
    with pytest.raises(CheckpointError) as info:
        Trainer(cfg, run_dir=tmp_path / "empty", resume=True)
    assert "no checkpoint" in str(info.value)


def test_existing_run_dir_without_resume_refuses(tmp_path, overrides):
    cfg = build_config(overrides=overrides("total_steps=128", "ppo.epochs=1"))
    run_dir = tmp_path / "run"
    tr = Trainer(cfg, run_dir=run_dir)
    try:
        tr.train()
    finally:
        tr.close()
    before = (run_dir / "metrics.csv").read_text()
    with pytest.raises(ExplabError) as info:
        Trainer(cfg, run_dir=run_dir)
    assert "--resume" in str(info.value)
    assert (run_dir / "metrics.csv").read_text() == before  # nothing was overwritten


# ----------------------------------------------------------------------------- safe format
def _payload(step: int, **extra) -> dict:
    return {"global_step": step, "w": torch.full((3,), float(step)), **extra}


def test_numpy_values_and_big_ints_round_trip_exactly(tmp_path):
    import numpy as np

    from explab.training.checkpoint import save_checkpoint

    arrays = {
        "i64": np.array([-(2**62), 0, 2**62 + 1], dtype=np.int64),
        "bool": np.array([[True, False], [False, True]]),
        "u8": np.arange(256, dtype=np.uint8).reshape(16, 16),
        "f64": np.array([np.pi, -0.0, np.inf, np.nan, 5e-324]),
        "f32": np.linspace(0, 1, 7, dtype=np.float32),
        "u32": np.array([2**32 - 1, 7], dtype=np.uint32),
        "i8": np.array([-128, 127], dtype=np.int8),
        "c128": np.array([1 + 2j, -3.5j]),
        "big_endian": np.array([1, 2**30], dtype=">i4"),
        "fortran": np.asfortranarray(np.arange(12, dtype=np.int16).reshape(3, 4)),
        "strided": np.arange(20, dtype=np.float64)[::3],
        "zero_d": np.array(3.25),
        "empty": np.zeros((0, 3), dtype=np.int32),
        "structured": np.array([(1, 2.5), (3, -1.0)], dtype=[("a", "<i4"), ("b", "<f8")]),
    }
    scalars = {"f64": np.float64(0.1), "i64": np.int64(-5), "bool": np.bool_(True), "f32": np.float32(1e-3)}
    big = [2**127 + 12345, -(2**100) - 1, 2**64, 2**5000 + 3]
    pcg = np.random.default_rng(7).bit_generator.state  # holds 128-bit ints
    payload = _payload(
        5, arrays=arrays, nested=[(arrays["i64"], {"deep": arrays["bool"]})], scalars=scalars,
        big=big, pcg=pcg, blob=b"\x00\xffbytes", py=(1, 2.5, "s", None, True),
    )
    path = tmp_path / "checkpoints" / "latest.pt"
    save_checkpoint(path, payload)

    # The file itself holds nothing weights_only refuses (no numpy objects, no code).
    raw = torch.load(path, weights_only=True)
    assert raw["format_version"] == 2

    ck = load_checkpoint(path)
    for name, arr in arrays.items():
        out = ck["arrays"][name]
        assert type(out) is np.ndarray and out.dtype == arr.dtype and out.shape == arr.shape, name
        assert out.tobytes() == arr.tobytes(), name
        assert out.flags.writeable, name
    assert ck["arrays"]["fortran"].flags.f_contiguous
    assert ck["nested"][0][0].dtype == np.int64 and ck["nested"][0][1]["deep"].dtype == np.bool_
    assert isinstance(ck["nested"], list) and isinstance(ck["nested"][0], tuple)
    for name, value in scalars.items():
        assert type(ck["scalars"][name]) is type(value) and ck["scalars"][name] == value, name
    assert ck["big"] == big and all(type(v) is int for v in ck["big"])
    assert ck["pcg"] == pcg
    restored = np.random.default_rng()
    restored.bit_generator.state = ck["pcg"]
    assert restored.integers(2**62, size=4).tolist() == np.random.default_rng(7).integers(2**62, size=4).tolist()
    assert ck["blob"] == b"\x00\xffbytes" and ck["py"] == (1, 2.5, "s", None, True)


def test_module_state_dict_keeps_its_metadata(tmp_path):
    import numpy as np

    from explab.training.checkpoint import save_checkpoint

    net = torch.nn.Sequential(torch.nn.Linear(2, 2), torch.nn.BatchNorm1d(2))
    sd = net.state_dict()
    save_checkpoint(tmp_path / "latest.pt", _payload(1, policy=sd, arr=np.ones(2)))
    out = load_checkpoint(tmp_path / "latest.pt")["policy"]
    assert out._metadata == sd._metadata
    assert all(torch.equal(out[k], v) for k, v in sd.items())


def test_unsaveable_values_are_refused_before_writing(tmp_path):
    from explab.training.checkpoint import save_checkpoint

    path = tmp_path / "checkpoints" / "latest.pt"
    with pytest.raises(CheckpointError) as info:
        save_checkpoint(path, _payload(1, extra={"thing": object()}))
    assert "payload['extra']['thing']" in str(info.value)
    assert not path.parent.exists() or not any(path.parent.iterdir())


def test_rng_state_round_trips_through_a_checkpoint(tmp_path):
    import random

    import numpy as np

    from explab.core.seeding import rng_state, seed_everything, set_rng_state
    from explab.training.checkpoint import save_checkpoint

    def draws() -> tuple:
        return (
            [random.random() for _ in range(3)], random.gauss(0, 1), random.getrandbits(200),
            np.random.rand(3).tolist(), np.random.randn(3).tolist(), np.random.randint(0, 2**31, 3).tolist(),
            torch.rand(3).tolist(), torch.randn(3).tolist(),
        )

    seed_everything(11)
    draws()
    random.gauss(0, 1)  # leaves a cached gaussian in Python's state
    np.random.randn(1)  # and in numpy's (has_gauss=1)
    save_checkpoint(tmp_path / "latest.pt", _payload(1, rng=rng_state()))
    expected = draws()

    seed_everything(999)
    draws()
    set_rng_state(load_checkpoint(tmp_path / "latest.pt")["rng"])
    assert draws() == expected
    assert draws() != expected  # the generators moved on, so the equality above is not trivial


# ----------------------------------------------------------------------------- history
def _steps(directory) -> list[str]:
    return sorted(p.name for p in directory.glob("step_*.pt"))


def test_history_keeps_the_newest_step_files(tmp_path):
    from explab.training.checkpoint import save_checkpoint

    ckdir = tmp_path / "checkpoints"
    for step in (128, 256, 384):
        save_checkpoint(ckdir / "latest.pt", _payload(step), keep=2)
    assert _steps(ckdir) == ["step_000000000256.pt", "step_000000000384.pt"]
    assert (ckdir / "latest.pt").read_bytes() == (ckdir / "step_000000000384.pt").read_bytes()
    assert load_checkpoint(ckdir / "latest.pt")["global_step"] == 384
    assert sorted(p.name for p in ckdir.iterdir()) == ["latest.pt", *_steps(ckdir)]  # no temp files left

    for step in (512, 640, 768, 896):
        save_checkpoint(ckdir / "latest.pt", _payload(step))  # the trainer's call: keep=3
    assert _steps(ckdir) == [f"step_{s:012d}.pt" for s in (640, 768, 896)]


def test_resuming_from_an_older_step_drops_the_abandoned_future(tmp_path):
    from explab.training.checkpoint import save_checkpoint

    ckdir = tmp_path / "checkpoints"
    for step in (100, 200, 300):
        save_checkpoint(ckdir / "latest.pt", _payload(step))
    save_checkpoint(ckdir / "latest.pt", _payload(250))
    assert _steps(ckdir) == [f"step_{s:012d}.pt" for s in (100, 200, 250)]
    assert load_checkpoint(ckdir / "latest.pt")["global_step"] == 250


def test_corrupt_latest_falls_back_to_its_step_file(tmp_path, capsys):
    import warnings

    from explab.training.checkpoint import save_checkpoint

    ckdir = tmp_path / "checkpoints"
    for step in (128, 256, 384):
        save_checkpoint(ckdir / "latest.pt", _payload(step), keep=2)
    latest = ckdir / "latest.pt"
    _truncate(latest)  # in place: step_384 is a file of its own, so it is not hit

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a notice of explab's own, not a Python warning
        ck = load_checkpoint(latest)
    assert ck["global_step"] == 384 and torch.equal(ck["w"], torch.full((3,), 384.0))
    # one line on stderr: what was wrong, with torch's reason once and briefly, and what was used
    assert capsys.readouterr().err == (
        f"explab: checkpoint '{latest}' is corrupt or truncated (RuntimeError: PytorchStreamReader "
        "failed reading zip archive: failed finding central directory): loaded "
        f"'{ckdir / 'step_000000000384.pt'}' (step 384) instead\n")
    _truncate(ckdir / "step_000000000384.pt")
    notes: list[str] = []
    assert load_checkpoint(latest, note=notes.append)["global_step"] == 256  # then the one before
    assert len(notes) == 1 and notes[0].count("corrupt or truncated") == 2
    assert notes[0].endswith(f"loaded '{ckdir / 'step_000000000256.pt'}' (step 256) instead")


def test_missing_latest_falls_back_to_the_newest_step(tmp_path):
    from explab.training.checkpoint import save_checkpoint

    ckdir = tmp_path / "checkpoints"
    for step in (128, 256):
        save_checkpoint(ckdir / "latest.pt", _payload(step))
    (ckdir / "latest.pt").unlink()
    notes: list[str] = []
    assert load_checkpoint(ckdir / "latest.pt", note=notes.append)["global_step"] == 256
    assert notes == [(f"checkpoint '{ckdir / 'latest.pt'}' is missing: loaded "
                      f"'{ckdir / 'step_000000000256.pt'}' (step 256) instead")]


def test_every_file_truncated_gives_one_checkpoint_error(tmp_path):
    from explab.training.checkpoint import save_checkpoint

    ckdir = tmp_path / "checkpoints"
    for step in (128, 256, 384):
        save_checkpoint(ckdir / "latest.pt", _payload(step))
    for path in ckdir.iterdir():
        path.write_bytes(path.read_bytes()[:100])
    notes: list[str] = []
    with pytest.raises(CheckpointError) as info:
        load_checkpoint(ckdir / "latest.pt", note=notes.append)
    assert not notes
    assert "corrupt" in str(info.value) and str(ckdir / "latest.pt") in str(info.value)
    assert "3 step checkpoint(s)" in str(info.value)
