"""Interleaved A/B of the off-board loop benchmark: a baseline tree against this one.

Runs ``benchmarks/offboard_loop.py`` (this tree's script, so both sides are measured the same
way) once per rate and tree, alternating baseline, candidate, baseline, candidate ... for
``--pairs`` pairs, each child importing coaxgcs from its own tree (``PYTHONPATH``; checked from
what the child reports). Prints each run's figures, then the medians and the candidate/baseline
ratios per rate, and one JSON line (the last line).

A baseline tree is a worktree of another commit, e.g.
``git worktree add /tmp/old_f4c494e f4c494e``; then::

    .venv/bin/python benchmarks/offboard_ab.py --baseline /tmp/old_f4c494e --pairs 3

Compare the wire latency (ATTITUDE read -> command written, from the log's ``/mavlink/raw``):
the loop's own ``latency`` starts its clock at the frame's read since f4c494e, at the
listener's call before, so its figures do not compare across that change.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent.parent
SCRIPT = HERE / "benchmarks" / "offboard_loop.py"
FIGURES = (
    "wire_ms_p50",
    "wire_ms_p99",
    "wire_missed",
    "latency_ms_p50",
    "latency_ms_p99",
    "missed_cycles",
    "link_cpu_ms_per_s",
    "recorder_cpu_ms_per_s",
    "sitl_cpu_ms_per_s",
)


def run_once(tree: Path, rate_hz: float) -> dict[str, Any]:
    """One benchmark run at ``rate_hz`` with coaxgcs imported from ``tree``."""
    env = dict(os.environ, PYTHONPATH=str(tree))
    proc = subprocess.run(
        [sys.executable, str(SCRIPT), "--rate", f"{rate_hz:g}"],
        env=env,
        capture_output=True,
        text=True,
        check=False,
    )
    lines = proc.stdout.strip().splitlines()
    if proc.returncode != 0 or not lines:
        raise SystemExit(f"offboard_ab: run in {tree} failed:\n{proc.stdout}\n{proc.stderr}")
    out: dict[str, Any] = json.loads(lines[-1])
    if Path(out["coaxgcs"]).resolve() != tree.resolve():
        raise SystemExit(f"offboard_ab: the run for {tree} imported coaxgcs from {out['coaxgcs']}")
    print(f"  {tree.name:>14}: {lines[-2].strip()}", flush=True)
    return out


def _load() -> str:
    one, five, _ = os.getloadavg()
    return f"{one:.2f}/{five:.2f}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", type=Path, required=True, help="the other revision's tree")
    parser.add_argument("--tree", type=Path, default=HERE, help="the candidate (default: this)")
    parser.add_argument("--pairs", type=int, default=3, help="runs of each tree per rate")
    parser.add_argument("--rate", type=float, action="append", help="Hz (default 100 and 250)")
    args = parser.parse_args(argv)
    if args.pairs < 1:
        parser.error("--pairs: expected at least 1")
    for tree in (args.baseline, args.tree):
        if not (tree / "coaxgcs" / "__init__.py").is_file():
            parser.error(f"{tree}: not a coaxgcs tree (no coaxgcs/__init__.py)")
    rates = args.rate or [100.0, 250.0]
    sides = {"baseline": args.baseline, "candidate": args.tree}
    runs: dict[tuple[str, float], list[dict[str, Any]]] = {}
    print(f"off-board A/B {time.strftime('%Y-%m-%d %H:%M')}: baseline {args.baseline}, "
          f"candidate {args.tree}, {args.pairs} pairs, load {_load()}", flush=True)  # fmt: skip
    for i in range(args.pairs):
        for rate in rates:
            for side, tree in sides.items():
                print(f"pair {i + 1} {rate:g} Hz {side} (load {_load()})", flush=True)
                runs.setdefault((side, rate), []).append(run_once(tree, rate))
    summary: dict[str, Any] = {"load_end": _load()}
    print(f"medians of {args.pairs} runs (load at the end {_load()}):")
    for rate in rates:
        tag = f"{rate:.0f}hz"
        for fig in FIGURES:
            med = {
                side: statistics.median(r[f"{fig}_{tag}"] for r in runs[(side, rate)])
                for side in sides
            }
            ratio = med["candidate"] / med["baseline"] if med["baseline"] else float("nan")
            summary[f"{fig}_{tag}"] = {**med, "ratio": round(ratio, 3)}
            print(f"  {rate:5.0f} Hz {fig:<15} baseline {med['baseline']:8.3f}  candidate "
                  f"{med['candidate']:8.3f}  ratio {ratio:5.2f}")  # fmt: skip
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
