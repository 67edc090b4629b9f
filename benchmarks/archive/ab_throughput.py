"""Archived one-off (issue 43): the spine refactor against f77e8b9, after / before 0.86-1.00 per
row (rgb PPO + RND 1.16 on the quiet rerun); cited in docs/performance.md, "The spine refactor
against the commit before it".

Before/after throughput: ``benchmarks/speed/throughput.py`` of an earlier commit and of the
working tree, run in alternating rounds in one session, so the VM's drift hits both alike.

    python benchmarks/archive/ab_throughput.py --before f77e8b9 --rounds 5 -- --steps 20000 --obs symbolic rgb

Each round runs each side's own throughput.py (with its own config keys) on its own source
tree (``PYTHONPATH``), in a fresh process; the table gives the median steps/s per row and the
ratio after/before.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _worktree(rev: str) -> Path:
    path = Path(tempfile.gettempdir()) / f"explab-ab-{rev}"
    if not path.exists():
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(path), rev],
                       check=True, capture_output=True)
    return path


def _run(tree: Path, args: list[str]) -> dict[str, float]:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "t.json"
        env = {**os.environ, "PYTHONPATH": str(tree / "src")}
        script = next(p for p in (tree / "benchmarks" / "speed" / "throughput.py",
                                  tree / "benchmarks" / "throughput.py") if p.is_file())  # moved in issue 43
        subprocess.run([sys.executable, str(script), *args, "--json", str(out)],
                       check=True, env=env, capture_output=True, cwd=tree)
        data = json.loads(out.read_text())
    rows = data["results"]
    return {f"{r['obs']} {r['what']}": float(r["steps_per_s"]) for r in rows}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--before", required=True, help="the commit to compare against")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("rest", nargs=argparse.REMAINDER, help="-- then throughput.py's arguments")
    args = parser.parse_args()
    rest = args.rest[1:] if args.rest[:1] == ["--"] else args.rest
    trees = {"before": _worktree(args.before), "after": ROOT}
    seen: dict[str, dict[str, list[float]]] = {"before": {}, "after": {}}
    for i in range(args.rounds):
        order = ("before", "after") if i % 2 == 0 else ("after", "before")
        for side in order:
            for row, sps in _run(trees[side], rest).items():
                seen[side].setdefault(row, []).append(sps)
        print(f"round {i + 1}/{args.rounds} done", flush=True)
    print(f"\n| row | before ({args.before}) | after | after / before |\n|---|---:|---:|---:|")
    for row in seen["before"]:
        b, a = statistics.median(seen["before"][row]), statistics.median(seen["after"].get(row, [float("nan")]))
        print(f"| {row} | {b:,.0f} | {a:,.0f} | {a / b:.3f} |")


if __name__ == "__main__":
    main()
