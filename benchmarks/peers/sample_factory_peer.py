"""Training throughput of explab's ViZDoom LSTM-A2C against Sample Factory 2.1.1's APPO, side by
side on the same machine (issue 27):

    python benchmarks/peers/sample_factory_peer.py [--install] [--rounds 2] [--seconds 150]
                                             [--warmup 10] [--cases sf-shipped sf-matched explab]
                                             [--sf-venv .bench/sf-venv] [--out FILE]

Sample Factory pins numpy<2 and gymnasium<1.0, so it cannot live in explab's venv: ``--install``
creates ``.bench/sf-venv`` (``python3 -m venv``) and pip-installs ``sample-factory==2.1.1``,
the vizdoom that explab runs on, numpy<2 and gymnasium<1.0 there, with a constraints file that
holds torch at exactly the build installed beside explab (so pip fails rather than download
another torch). It is skipped where that venv already imports the right versions.

The cases, in alternating order each round (A B C, then C B A, ...), each one process started
afresh in a temporary directory and timed over ``--seconds`` of training after ``--warmup``
seconds of it (start-up, before the first trained batch or metrics row, is not counted):

- ``sf-shipped``: Sample Factory's own example as its docs run it on a CPU,
  ``python -m sf_examples.vizdoom.train_vizdoom --env=doom_my_way_home --algo=APPO
  --use_rnn=True --num_workers=2 --num_envs_per_worker=4 --device=cpu --wide_aspect_ratio=False``:
  160x120 frames resized to 128x72 RGB, ``convnet_simple`` (3 convs) + FC 512, GRU 512.
- ``sf-matched``: the same at a frame size and network comparable to explab's:
  ``--res_w=42 --res_h=42 --rnn_size=256 --encoder_conv_mlp_layers 256`` (42x42 RGB,
  ``convnet_simple`` + FC 256, GRU 256). Issue 27 wrote ``--encoder_mlp_layers 256``, but in
  Sample Factory 2.1.1 that option is read only by the MLP encoder of vector observations
  (``sample_factory/model/encoder.py``); the FC layer after the conv head of an image encoder is
  ``--encoder_conv_mlp_layers`` (default ``[512]``), so that is the one set here.
- ``explab``: ``explab train vizdoom-a2c env.id=vizdoom:MyWayHome-Dense`` (the same map as
  ``doom_my_way_home``, whose reward is dense), as shipped: 42x42 gray from 160x120 frames,
  the "universe" 4-conv encoder, LSTM 256, 16 envs in a worker process, the next rollout
  collected while the learner trains (overlap, the preset's setting), A2C 20-step
  rollouts, one torch thread. Only its periodic evaluation is switched off
  (``eval.every_steps=0``; Sample Factory's APPO evaluates nothing while it trains) and the
  progress bar (``progress=false``, stdout is a log file here).

**What Sample Factory counts.** Its runner logs, every 5 s, ``Fps is (10 sec: .., 60 sec: ..,
300 sec: ..). Total num frames: N. Throughput: 0: ... Samples: S. ...``. ``Total num frames``
is the learner's ``env_steps``: the samples it has *trained on* times ``env_frameskip`` (4 for
Doom) because ``--summaries_use_frameskip`` is True by default, so it counts simulated frames,
not agent steps; the ``Fps`` numbers are rates of that count. ``Samples`` is what the inference
worker has *collected*: observations, i.e. agent steps, without frameskip. This script takes
two log lines (the first after ``--warmup`` seconds of training and the last) and reports
``delta(Total num frames) / delta(t) / frameskip`` as Sample Factory's agent steps/s (frames/s
= that x 4), and ``delta(Samples) / delta(t)`` as a cross-check (collected rather than trained;
the two agree to within the learner's batch of 1024 samples). ``Total num frames`` grows in
whole batches (4096 frames), which over a 150 s window is about 1% of the count.

**What explab counts.** ``train/steps_per_s`` of each metrics.csv row (one row per A2C update
of 16 x 20 agent steps: collect + learn, timed by the trainer). Reported: the median of the
rows after the first one (the first holds the warm-up). Cross-check: the step count of the
last row, sampled by this script once a second, over wall time from ``--warmup`` seconds after
the first row to the end. Both sides step with a frameskip of 4, so frames/s = agent steps/s x 4.

Each case's number is the median over the rounds. The last column is explab's agent steps/s
over that row's, i.e. the ratio explab / Sample Factory for the matched and the as-shipped
case. On a shared machine (2 cores here) other jobs slow every case: compare rows of one run.
Every child is started in a session of its own and its whole process group is killed at the
end (Sample Factory spawns worker processes), so nothing outlives the script.
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import re
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from datetime import datetime
from importlib import metadata
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SF_VENV = ROOT / ".bench" / "sf-venv"
SF_VERSION = "2.1.1"
FRAMESKIP = 4  # Sample Factory's env_frameskip for Doom, and explab's vizdoom.frame_skip
EXPLAB = Path(sys.executable).with_name("explab")


# ----------------------------------------------------------------------------------- install

def _version(dist: str) -> str | None:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return None


def _locked(dist: str) -> str | None:
    """The version requirements.lock pins ``dist`` at."""
    try:
        for line in (ROOT / "requirements.lock").read_text().splitlines():
            name, _, ver = line.strip().partition("==")
            if ver and name.lower() == dist.lower():
                return ver
    except OSError:
        pass
    return None


def sf_python(venv: Path = SF_VENV) -> Path:
    return venv / "bin" / "python"


def sf_requirements(torch_version: str, vizdoom_version: str) -> tuple[list[str], str]:
    """The packages pip installs into Sample Factory's venv and the constraints file's text."""
    reqs = [f"torch=={torch_version}", f"sample-factory=={SF_VERSION}",
            f"vizdoom=={vizdoom_version}", "numpy<2", "gymnasium<1.0"]
    constraints = f"torch=={torch_version}\nnumpy<2\ngymnasium<1.0\n"
    return reqs, constraints


def venv_versions(python: Path, dists: list[str]) -> dict[str, str | None]:
    """``dists``' installed versions in the interpreter ``python`` (None: not installed)."""
    code = ("import importlib.metadata as m, json, sys\n"
            "out = {}\n"
            "for d in sys.argv[1:]:\n"
            "    try: out[d] = m.version(d)\n"
            "    except m.PackageNotFoundError: out[d] = None\n"
            "print(json.dumps(out))\n")
    import json

    try:
        res = subprocess.run([str(python), "-c", code, *dists], capture_output=True, text=True,
                             check=False, timeout=60)
        return json.loads(res.stdout)
    except (OSError, ValueError, subprocess.TimeoutExpired):
        return dict.fromkeys(dists)


def sf_available(venv: Path = SF_VENV) -> bool:
    py = sf_python(venv)
    return py.exists() and subprocess.call(
        [str(py), "-c", "import sample_factory, vizdoom, sf_examples.vizdoom.train_vizdoom"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=tempfile.gettempdir()) == 0


def install_sf(venv: Path = SF_VENV) -> None:
    """Create Sample Factory's venv and pip-install it there, torch held at the build installed
    here; skipped where the venv already has the wanted versions and imports them."""
    torch_version = _version("torch")
    if torch_version is None:
        raise SystemExit("torch is not installed in this environment; install explab first")
    vizdoom_version = _version("vizdoom") or _locked("vizdoom")
    if vizdoom_version is None:
        raise SystemExit("no vizdoom version to match (not installed here, not in requirements.lock)")
    want = {"sample-factory": SF_VERSION, "torch": torch_version, "vizdoom": vizdoom_version}
    if sf_python(venv).exists():
        have = venv_versions(sf_python(venv), list(want))
        if have == want and sf_available(venv):
            print(f"Sample Factory {SF_VERSION} is already installed in {venv}", file=sys.stderr)
            return
    else:
        # python3 -m venv with the interpreter explab's venv was made from, not that venv's
        base = getattr(sys, "_base_executable", None) or "python3"
        print(f"+ {base} -m venv {venv}", file=sys.stderr, flush=True)
        venv.parent.mkdir(parents=True, exist_ok=True)
        subprocess.run([base, "-m", "venv", str(venv)], check=True)
    reqs, constraints = sf_requirements(torch_version, vizdoom_version)
    cfile = venv / "constraints.txt"
    cfile.write_text(constraints)
    cmd = [str(sf_python(venv)), "-m", "pip", "install", "--quiet", "--constraint", str(cfile),
           *reqs]
    print("+", " ".join(cmd), file=sys.stderr, flush=True)
    rc = subprocess.call(cmd)
    if rc != 0:
        raise SystemExit(f"pip failed (exit {rc}) installing {reqs} into {venv}")
    have = venv_versions(sf_python(venv), list(want))
    if have != want:  # pragma: no cover - the pins forbid it
        raise SystemExit(f"{venv} has {have}, wanted {want}")


# ----------------------------------------------------------------------------------- parsing

_ANSI = re.compile(r"\x1b\[[0-9;]*m")
_FPS = re.compile(
    r"\[(?P<t>\d{4}-\d\d-\d\d \d\d:\d\d:\d\d,\d{3})\]\[\d+\] Fps is \((?P<fps>[^)]*)\)\. "
    r"Total num frames: (?P<frames>\d+)\. Throughput: (?P<thr>.*?)\. Samples: (?P<samples>\d+)\.")


@dataclass(frozen=True)
class FpsRecord:
    """One of Sample Factory's "Fps is ..." log lines."""

    t: float  # seconds since the epoch, from the line's timestamp
    frames: int  # "Total num frames": trained samples x frameskip
    samples: int  # "Samples": collected agent steps
    fps: dict[int, float]  # its own windows: {10: .., 60: .., 300: ..} frames/s (nan at first)


def parse_fps_line(line: str) -> FpsRecord | None:
    m = _FPS.search(_ANSI.sub("", line))
    if m is None:
        return None
    t = datetime.strptime(m["t"], "%Y-%m-%d %H:%M:%S,%f").timestamp()
    fps = {}
    for part in m["fps"].split(","):
        key, _, value = part.strip().partition(" sec:")
        if key.isdigit():
            fps[int(key)] = float(value)
    return FpsRecord(t, int(m["frames"]), int(m["samples"]), fps)


def parse_fps_log(text: str) -> list[FpsRecord]:
    return [r for r in map(parse_fps_line, text.splitlines()) if r is not None]


@dataclass
class Rate:
    steps_per_s: float  # agent steps/s (the number reported)
    check_per_s: float  # the cross-check, agent steps/s
    seconds: float  # the window measured
    detail: dict = field(default_factory=dict)


def sf_rate(records: list[FpsRecord], warmup: float, frameskip: int = FRAMESKIP) -> Rate | None:
    """Sample Factory's agent steps/s from its log: trained frames / frameskip over the window
    from the first line ``warmup`` s after training began (first line with frames > 0) to the
    last line; collected ``Samples`` over the same window as the cross-check."""
    trained = [r for r in records if r.frames > 0]
    if not trained:
        return None
    start = next((r for r in trained if r.t >= trained[0].t + warmup), None)
    end = trained[-1]
    if start is None or end.t <= start.t:
        return None
    dt = end.t - start.t
    return Rate((end.frames - start.frames) / dt / frameskip, (end.samples - start.samples) / dt,
                dt, {"frames": end.frames - start.frames, "samples": end.samples - start.samples,
                     "sf_fps_60s": end.fps.get(60, float("nan"))})


def training_seconds(records: list[FpsRecord]) -> float:
    """How long Sample Factory has been training, by its log (0 before the first batch)."""
    trained = [r for r in records if r.frames > 0]
    return trained[-1].t - trained[0].t if trained else 0.0


def read_metrics(path: Path) -> list[dict[str, str]]:
    try:
        with open(path, newline="") as fh:
            return list(csv.DictReader(fh))
    except (OSError, csv.Error):
        return []


def explab_rate(rows: list[dict[str, str]], polls: list[tuple[float, int]],
                warmup: float) -> Rate | None:
    """explab's agent steps/s: the median ``train/steps_per_s`` of the metrics rows after the
    first; cross-check: the polled step count over wall time, from ``warmup`` s after the first
    poll that saw a row to the last poll."""
    sps = []
    for row in rows[1:]:
        try:
            sps.append(float(row["train/steps_per_s"]))
        except (KeyError, ValueError):
            continue
    if not sps:
        return None
    check, dt = float("nan"), 0.0
    if polls:
        start = next((p for p in polls if p[0] >= polls[0][0] + warmup), None)
        if start is not None and polls[-1][0] > start[0]:
            dt = polls[-1][0] - start[0]
            check = (polls[-1][1] - start[1]) / dt
    return Rate(statistics.median(sps), check, dt, {"rows": len(sps)})


# ----------------------------------------------------------------------------------- commands

@dataclass(frozen=True)
class Case:
    key: str
    label: str
    frame: str
    network: str


CASES = {
    "sf-shipped": Case("sf-shipped", f"Sample Factory {SF_VERSION} APPO, as shipped", "128x72x3",
                       "convnet_simple + FC 512, GRU 512"),
    "sf-matched": Case("sf-matched", f"Sample Factory {SF_VERSION} APPO, matched", "42x42x3",
                       "convnet_simple + FC 256, GRU 256"),
    "explab": Case("explab", "explab A2C (vizdoom-a2c)", "42x42x1",
                   "universe 4-conv, LSTM 256"),
}
#: explab's cases: the preset and the overrides of each (issue 42: LSTM-A2C, SGEM and RND, fp32
#: and bf16); "explab" is the one the ratios are taken against
EXPLAB_CASES: dict[str, tuple[str, tuple[str, ...]]] = {"explab": ("vizdoom-a2c", ())}
for _method, _label in (("a2c", "A2C"), ("sgem", "SGEM"), ("rnd", "RND")):
    for _prec in ("fp32", "bf16"):
        _key = "explab" + ("" if _method == "a2c" else f"-{_method}") + ("" if _prec == "fp32" else "-bf16")
        EXPLAB_CASES[_key] = (f"vizdoom-{_method}", () if _prec == "fp32" else ("precision=bf16",))
        CASES[_key] = Case(_key, f"explab {_label} (vizdoom-{_method}{', bf16' if _prec == 'bf16' else ''})",
                           "42x42x1", "universe 4-conv, LSTM 256")
SF_BASE = ["--env=doom_my_way_home", "--algo=APPO", "--use_rnn=True", "--num_workers=2",
           "--num_envs_per_worker=4", "--device=cpu", "--wide_aspect_ratio=False"]
SF_MATCHED = ["--res_w=42", "--res_h=42", "--rnn_size=256", "--encoder_conv_mlp_layers", "256"]


def sf_command(python: Path, key: str, train_dir: Path, experiment: str,
               max_seconds: int) -> list[str]:
    """Sample Factory's ViZDoom example for case ``key``, writing under ``train_dir``; its own
    ``--train_for_seconds`` is only a backstop (the script stops it by signal)."""
    cmd = [str(python), "-m", "sf_examples.vizdoom.train_vizdoom", *SF_BASE,
           f"--train_dir={train_dir}", f"--experiment={experiment}",
           f"--train_for_seconds={max_seconds}", "--with_wandb=False"]
    if key == "sf-matched":
        cmd += SF_MATCHED
    elif key != "sf-shipped":
        raise ValueError(f"not a Sample Factory case: {key}")
    return cmd


def explab_command(explab: Path, run_dir: Path, env_id: str = "vizdoom:MyWayHome-Dense",
                   total_steps: int = 100_000_000, case: str = "explab") -> list[str]:
    preset, extra = EXPLAB_CASES[case]
    return [str(explab), "train", preset, "--run-dir", str(run_dir),
            f"env.id={env_id}", f"total_steps={total_steps}", "eval.every_steps=0",
            "progress=false", *extra]


# ----------------------------------------------------------------------------------- running

def _stop(proc: subprocess.Popen, sig: int, grace: float) -> None:
    """``sig`` to the leader, then SIGKILL to its whole process group after ``grace`` s (or at
    once, if the leader has exited: its workers may not have)."""
    if proc.poll() is None:
        try:
            proc.send_signal(sig)
        except ProcessLookupError:
            pass
        try:
            proc.wait(timeout=grace)
        except subprocess.TimeoutExpired:
            pass
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass
    proc.wait()


def _tail(path: Path, n: int = 25) -> str:
    try:
        return "\n".join(_ANSI.sub("", path.read_text(errors="replace")).splitlines()[-n:])
    except OSError:
        return ""


def run_case(case: str, args: argparse.Namespace) -> Rate:
    """One timed process of ``case``; raises RuntimeError with its log's tail on failure."""
    with tempfile.TemporaryDirectory(prefix=f"sfpeer-{case}-") as tmp:
        tmp_path = Path(tmp)
        log = tmp_path / "log.txt"
        budget = args.startup_timeout + args.warmup + args.seconds
        mine = case in EXPLAB_CASES
        if mine:
            run_dir = tmp_path / "run"
            cmd = explab_command(args.explab, run_dir, case=case)
        else:
            cmd = sf_command(sf_python(args.sf_venv), case, tmp_path / "train_dir", f"peer-{case}",
                             int(budget + 60))
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        print(f"+ [{case}] {' '.join(cmd)}", file=sys.stderr, flush=True)
        with open(log, "w") as out:
            proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, cwd=tmp,
                                    env=env, start_new_session=True)
        polls: list[tuple[float, int]] = []
        t_start = time.monotonic()
        try:
            while True:
                time.sleep(1.0)
                done = proc.poll() is not None
                if mine:
                    rows = read_metrics(run_dir / "metrics.csv")
                    if rows:
                        try:
                            polls.append((time.monotonic(), int(float(rows[-1]["step"]))))
                        except (KeyError, ValueError):
                            pass
                    trained = polls[-1][0] - polls[0][0] if polls else 0.0
                else:
                    trained = training_seconds(parse_fps_log(log.read_text(errors="replace")))
                if trained >= args.warmup + args.seconds or done:
                    break
                if trained == 0.0 and time.monotonic() - t_start > args.startup_timeout:
                    break
        finally:
            # explab saves a checkpoint on SIGTERM; Sample Factory shuts down on SIGINT
            _stop(proc, signal.SIGTERM if mine else signal.SIGINT, args.grace)
        if mine:
            rate = explab_rate(read_metrics(run_dir / "metrics.csv"), polls, args.warmup)
        else:
            rate = sf_rate(parse_fps_log(log.read_text(errors="replace")), args.warmup)
        if rate is None:
            raise RuntimeError(f"{case}: no throughput measured (exit {proc.returncode}); "
                               f"last lines of its output:\n{_tail(log)}")
        return rate


# ----------------------------------------------------------------------------------- report

def _fmt(x: float, digits: int = 0) -> str:
    return "-" if math.isnan(x) else f"{x:,.{digits}f}"


def markdown_table(results: dict[str, list[Rate]]) -> str:
    med = {k: statistics.median(r.steps_per_s for r in v) for k, v in results.items() if v}
    ex = med.get("explab", float("nan"))
    lines = [("| case | frame (WxHxC) | network | agent steps/s | frames/s "
              "| cross-check steps/s | explab / this |"),
             "| --- | --- | --- | ---: | ---: | ---: | ---: |"]
    for key, rates in results.items():
        if not rates:
            continue
        c = CASES[key]
        sps = med[key]
        check = statistics.median(r.check_per_s for r in rates)
        rounds = ", ".join(_fmt(r.steps_per_s) for r in rates)
        lines.append(f"| {c.label} | {c.frame} | {c.network} | {_fmt(sps)} ({rounds}) | "
                     f"{_fmt(sps * FRAMESKIP)} | {_fmt(check)} | {_fmt(ex / sps, 2)} |")
    return "\n".join(lines)


def versions_text(args: argparse.Namespace) -> str:
    dists = ["torch", "numpy", "gymnasium", "vizdoom"]
    here = venv_versions(Path(sys.executable), ["explab", *dists])
    sf = venv_versions(sf_python(args.sf_venv), ["sample-factory", *dists])

    def fmt(d: dict[str, str | None]) -> str:
        return ", ".join(f"{k} {v or '-'}" for k, v in d.items())

    return (f"- explab venv ({Path(sys.executable).parent.parent}): {fmt(here)}\n"
            f"- Sample Factory venv ({args.sf_venv}): {fmt(sf)}")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--install", action="store_true",
                   help=f"create {SF_VENV.relative_to(ROOT)} with Sample Factory first")
    p.add_argument("--sf-venv", type=Path, default=SF_VENV, help="Sample Factory's own venv")
    p.add_argument("--explab", type=Path, default=EXPLAB, help="explab's CLI")
    p.add_argument("--cases", nargs="+", choices=list(CASES), default=list(CASES))
    p.add_argument("--rounds", type=int, default=2)
    p.add_argument("--seconds", type=float, default=150.0,
                   help="training seconds timed per case and round, after the warm-up")
    p.add_argument("--warmup", type=float, default=10.0,
                   help="training seconds before the timed window (after start-up)")
    p.add_argument("--startup-timeout", type=float, default=120.0,
                   help="give up on a case that has not trained after this many seconds")
    p.add_argument("--grace", type=float, default=20.0,
                   help="seconds a stopped case may take to exit before its group is killed")
    p.add_argument("--out", type=Path, help="also write the table (markdown) here")
    args = p.parse_args(argv)

    if args.install:
        install_sf(args.sf_venv)
    cases = list(args.cases)
    if any(c not in EXPLAB_CASES for c in cases) and not sf_available(args.sf_venv):
        print(f"Sample Factory is not installed in {args.sf_venv} (run with --install): "
              "its rows are skipped", file=sys.stderr)
        cases = [c for c in cases if c in EXPLAB_CASES]
    if not cases:
        return 1
    results: dict[str, list[Rate]] = {c: [] for c in cases}
    for r in range(args.rounds):
        for case in (cases if r % 2 == 0 else cases[::-1]):
            try:
                rate = run_case(case, args)
            except RuntimeError as err:
                print(err, file=sys.stderr)
                continue
            results[case].append(rate)
            print(f"  round {r + 1} {case}: {rate.steps_per_s:.0f} agent steps/s "
                  f"(cross-check {rate.check_per_s:.0f}) over {rate.seconds:.0f} s",
                  file=sys.stderr, flush=True)
    table = markdown_table(results)
    head = (f"ViZDoom MyWayHome, agent steps/s (frameskip {FRAMESKIP}: frames/s = x{FRAMESKIP}), "
            f"median of {args.rounds} round(s) of {args.seconds:.0f} s after {args.warmup:.0f} s "
            f"of warm-up, on {os.cpu_count()} CPU cores; rounds in brackets.")
    text = f"{head}\n\n{table}\n\nVersions:\n{versions_text(args)}\n"
    print(text)
    if args.out:
        args.out.write_text(text)
    return 0 if all(results.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
