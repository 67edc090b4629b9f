"""How far each bonus under ``precision=bf16`` is from the same model's fp32 bonus:

    python benchmarks/diagnoses/bf16_agreement.py [--world vizdoom|minigrid] [--passes 5] [--seed 0]

Each registered method is built and trained in fp32 on the bonus-health check's familiar
stream (explab.experiments.health: the world's warm-up, then ``--passes`` passes), so that its
familiar bonus is small, the case where rounding matters most. Then the same weights score
the check's stitched probes (familiar and novel continuations) twice, fp32 and bf16, each
from a copy of the method (EC's scoring writes its memory). Per transition, the error is
``|b_bf16 - b_fp32|`` over the fp32 bonus's mean distance from the method's floor (EC's
bonus is ``alpha * (beta - C)`` and can be 0); the table gives its median and 99th
percentile, the rank correlation, and the novel/familiar ratio both ways. The tolerance in
tests/core/test_precision.py is set from this table. ``--bf16-outputs`` runs the output layers in
bf16 as well, to show what keeping them in fp32 buys.
"""

from __future__ import annotations

import argparse
import copy
from typing import Any

import numpy as np
import torch

from explab.core.precision import Precision
from explab.experiments.health import World, build_method, stitch, warm_up
from explab.intrinsic.base import Bonus, IntrinsicReward


def _score(method: IntrinsicReward, batch: Any, precision: str) -> np.ndarray:
    m = copy.deepcopy(method)
    m.amp = Precision(precision)
    with torch.no_grad():
        out = m.compute(batch)
    bonus = out if isinstance(out, Bonus) else Bonus(out)
    values = bonus.values.float().flatten().numpy()
    if bonus.valid is not None:
        values = values[bonus.valid.flatten().numpy() > 0]
    return values


def agreement(method: IntrinsicReward, world: World, passes: int) -> dict[str, float]:
    """Train ``method`` in fp32 on ``world``'s familiar stream, then score its probes both
    ways; the error statistics of the bonus, and the novel/familiar ratio both ways."""
    method.amp = Precision("fp32")
    if method.needs_warmup:
        warm_up(method, world)
    for _ in range(passes):
        for batch in world.train.batches(world.num_steps):
            method.score(batch)
    out: dict[str, float] = {}
    means: dict[str, dict[str, float]] = {"fp32": {}, "bf16": {}}
    errs, pairs = [], []
    for part, tail in (("familiar", world.familiar), ("novel", world.novel)):
        batch, _ = stitch(world.head, tail)
        b32, b16 = _score(method, batch, "fp32"), _score(method, batch, "bf16")
        floor = method.bonus_floor
        scale = float(np.mean(np.abs(b32 - floor))) or 1.0
        errs.append(np.abs(b16 - b32) / scale)
        pairs.append((b32, b16))
        means["fp32"][part] = float(np.mean(b32 - floor))
        means["bf16"][part] = float(np.mean(b16 - floor))
    err = np.concatenate(errs)
    b32 = np.concatenate([p[0] for p in pairs])
    b16 = np.concatenate([p[1] for p in pairs])
    rank = lambda x: np.argsort(np.argsort(x))
    out["median_err"] = float(np.median(err))
    out["p99_err"] = float(np.quantile(err, 0.99))
    out["rank_corr"] = float(np.corrcoef(rank(b32), rank(b16))[0, 1])
    for p in ("fp32", "bf16"):
        out[f"ratio_{p}"] = means[p]["novel"] / max(means[p]["familiar"], 1e-12)
    return out


def main() -> None:
    from explab.experiments.health import minigrid_world, vizdoom_world
    from explab.experiments.presets import DOOM_METHODS
    from explab.registry import METHODS, load_components

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--world", choices=("vizdoom", "minigrid"), default="vizdoom")
    ap.add_argument("--passes", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--steps", type=int, default=1000, help="familiar training steps per env (vizdoom)")
    ap.add_argument("--bf16-outputs", action="store_true",
                    help="the output layers in bf16 too (no fp32_out): what the fp32 outputs save")
    args = ap.parse_args()
    torch.set_num_threads(1)
    load_components()
    if args.bf16_outputs:
        from explab.intrinsic import ec, icm, rnd, sgem

        for mod in (ec, icm, rnd, sgem):
            mod.fp32_out = lambda module, x: module(x).float()  # type: ignore[attr-defined]
    world = (vizdoom_world(steps=args.steps, seed=args.seed) if args.world == "vizdoom"
             else minigrid_world(seed=args.seed))
    print(f"{world.name}: bf16 against fp32, same weights (trained {args.passes} passes in fp32)")
    print("| method | median error | 99th pct error | rank correlation | novel/familiar fp32 | bf16 |")
    print("|---|---:|---:|---:|---:|---:|")
    for name in sorted(METHODS):
        section = copy.deepcopy(DOOM_METHODS.get(name, {}).get("intrinsic", {})) if args.world == "vizdoom" else {}
        section.pop("method", None)
        section.get("ec", {}).pop("pretrain_fraction", None)
        method = build_method(world, name, section, args.seed)
        r = agreement(method, world, args.passes)
        print(f"| {name} | {r['median_err']:.2%} | {r['p99_err']:.2%} | {r['rank_corr']:.4f} | "
              f"{r['ratio_fp32']:.3g} | {r['ratio_bf16']:.3g} |", flush=True)


if __name__ == "__main__":
    main()
