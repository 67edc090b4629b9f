"""How training speed and memory scale with the number of environments and the observation size.

    python benchmarks/speed/scaling.py [--steps 16384] [--out docs/img/scaling.png] [--json PATH]

Each point is PPO + RND trained in a fresh subprocess (so its peak RSS is its own), timed over
whole updates after one warm-up update, as ``benchmarks/speed/throughput.py`` does. Two sweeps:

- ``num_envs`` in 1, 2, 4, 8, 16, 32, 64 with the symbolic 7x7x3 view;
- the same on the fastest path: envpool's C++ MiniGrid with the ``minigrid-rnd`` preset's
  network (flat MLP, RND with [64, 64] layers);
- the pixel view at tile sizes 8, 12 and 16 (56x56, 84x84 and 112x112 RGB), 16 envs.

It prints a Markdown table and draws both sweeps (steps/s and peak RSS) into one PNG.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

CHILD = r"""
import json, resource, sys, tempfile, time
import torch
from explab.config import build_config
from explab.training import Trainer
args = json.loads(sys.argv[1])
torch.set_num_threads(1)
# The settings docs/performance.md's table was measured with (explab's defaults then), so that
# a rerun measures the same thing: one layout per env (seed 1), ext_coef 1, 64 warm-up steps
# and a quarter of each batch for the predictor at every num_envs (unset, update_proportion
# is now min(1, 32 / num_envs), which would change the sweep's RND cost from point to point).
pinned = ["minigrid.layout_seed=1", "intrinsic.ext_coef=1.0", "intrinsic.warmup_steps=64",
          "intrinsic.rnd.update_proportion=0.25"]
cfg = build_config(overrides=pinned + args["overrides"] + [
    "progress=false", "tensorboard=false", "eval.every_steps=0", "checkpoint_every_steps=0",
    "total_steps=1e12", "intrinsic.method=rnd", "intrinsic.int_coef=1.0", "torch_threads=1"])
with tempfile.TemporaryDirectory() as d:
    tr = Trainer(cfg, run_dir=d)
    tr.warmup()
    def update():
        s0 = None if tr.state is None else (tr.state[0].clone(), tr.state[1].clone())
        tr.collect(); tr.learn(s0); tr.update_idx += 1
    update()
    start, t0 = tr.global_step, time.perf_counter()
    while tr.global_step - start < args["steps"]:
        update()
    sps = (tr.global_step - start) / (time.perf_counter() - t0)
    buf = tr.buffer
    raw = buf.num_steps * buf.num_envs * buf.obs[0, 0].numel() * buf.obs.element_size()
    held = sum(t.numel() * t.element_size() for t in vars(buf).values() if isinstance(t, torch.Tensor))
    tr.close()
rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
print(json.dumps({"sps": sps, "rss_mb": rss, "rollout_raw_mb": raw / 2**20, "rollout_held_mb": held / 2**20}))
"""


def run_point(overrides: list[str], steps: int) -> dict:
    out = subprocess.run(
        [sys.executable, "-c", CHILD, json.dumps({"overrides": overrides, "steps": steps})],
        capture_output=True, text=True, check=False,
    )
    if out.returncode:
        raise SystemExit(f"point {overrides} failed:\n{out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--env", default="minigrid:MiniGrid-DoorKey-8x8-v0")
    p.add_argument("--steps", type=int, default=16384, help="timed steps per symbolic point")
    p.add_argument("--out", default="docs/img/scaling.png")
    p.add_argument("--json", default=None)
    args = p.parse_args()

    rows = []
    for n in (1, 2, 4, 8, 16, 32, 64):
        r = run_point([f"env.id={args.env}", f"env.num_envs={n}", "ppo.num_minibatches=4"], max(args.steps, 4 * 128 * n))
        rows.append({"sweep": "num_envs", "x": n, "obs": "symbolic 7x7x3", **r})
        print(f"num_envs={n:3d}  {r['sps']:8.0f} steps/s  peak RSS {r['rss_mb']:6.0f} MB", file=sys.stderr)
    fast = ["minigrid.backend=envpool", "model.encoder=mlp", "intrinsic.rnd.hidden=[64,64]",
            "intrinsic.rnd.embed_dim=64"]
    for n in (1, 2, 4, 8, 16, 32, 64):
        r = run_point([f"env.id={args.env}", f"env.num_envs={n}", "ppo.num_minibatches=4", *fast],
                      max(4 * args.steps, 4 * 128 * n))
        rows.append({"sweep": "num_envs_envpool", "x": n, "obs": "symbolic 7x7x3, envpool + MLP", **r})
        print(f"envpool num_envs={n:3d}  {r['sps']:8.0f} steps/s  peak RSS {r['rss_mb']:6.0f} MB", file=sys.stderr)
    for tile in (8, 12, 16):
        side = 7 * tile
        r = run_point([f"env.id={args.env}", "minigrid.obs=rgb", f"minigrid.tile_size={tile}", "env.num_envs=16"],
                      max(1, args.steps // 2))
        rows.append({"sweep": "obs_size", "x": side, "obs": f"rgb {side}x{side}x3", **r})
        print(f"rgb {side}x{side}  {r['sps']:8.0f} steps/s  peak RSS {r['rss_mb']:6.0f} MB  "
              f"rollout {r['rollout_held_mb']:.1f} MB held / {r['rollout_raw_mb']:.1f} MB raw", file=sys.stderr)

    print("| sweep | obs | num_envs | steps/s | peak RSS (MB) | rollout held / raw obs (MB) |")
    print("|---|---|---:|---:|---:|---:|")
    for r in rows:
        n = r["x"] if r["sweep"].startswith("num_envs") else 16
        print(f"| {r['sweep']} | {r['obs']} | {n} | {r['sps']:,.0f} | {r['rss_mb']:,.0f} | "
              f"{r['rollout_held_mb']:.1f} / {r['rollout_raw_mb']:.1f} |")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(rows, indent=2))

    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(15, 3.8))
    FigureCanvasAgg(fig)
    panels = (
        ("num_envs", "num_envs (Gymnasium MiniGrid, GridCNN)"),
        ("num_envs_envpool", "num_envs (envpool, MLP)"),
        ("obs_size", "pixel view side (16 envs, atlas)"),
    )
    for k, (sweep, xlabel) in enumerate(panels):
        pts = [r for r in rows if r["sweep"] == sweep]
        ax = fig.add_subplot(1, 3, k + 1)
        ax.plot([r["x"] for r in pts], [r["sps"] for r in pts], "o-", color="tab:blue")
        ax.set_xlabel(xlabel)
        ax.set_ylabel("PPO + RND steps/s", color="tab:blue")
        if sweep.startswith("num_envs"):
            ax.set_xscale("log", base=2)
        ax2 = ax.twinx()
        ax2.plot([r["x"] for r in pts], [r["rss_mb"] for r in pts], "s--", color="tab:red")
        ax2.set_ylabel("peak RSS (MB)", color="tab:red")
        ax.grid(alpha=0.3)
    fig.suptitle(f"explab scaling on {args.env.split(':', 1)[1]}, 1 torch thread")
    fig.tight_layout()
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print(f"\nplot: {args.out}", file=sys.stderr)


if __name__ == "__main__":
    main()
