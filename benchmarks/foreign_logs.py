#!/usr/bin/env python3
"""Foreign logs: coaxgcs's load + step analysis against the reference parser, side by side.

For each log, in fresh processes, ``--repeat`` times each (medians reported):

- coaxgcs: ``replay.load(path)`` then ``find_steps`` + ``step_metrics`` on roll (what
  ``coaxgcs replay`` does before drawing), from the interpreter's start;
- the reference tool a user already has, on the same file: pyulog's ``ulog_info`` for a
  ``.ulg``, pymavlink's ``mavlogdump.py --types ...`` (the types coaxgcs reads) for ``.tlog``
  and ``.bin``, output to /dev/null.

Logs: the real PX4 log kept in ``tests/data`` and any given on the command line; without
arguments a ``.tlog`` and a ``.bin`` of ``--minutes`` of flight are also written with the
test writers (synthetic, ArduPilot's layouts). The ratio is coaxgcs / reference (the issue's
target: at most 1.5). The last line is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent

_COAXGCS = (
    "import sys\n"
    "from replay import load\n"
    "from replay.metrics import step_metrics\n"
    "from replay.steps import find_steps\n"
    "log = load(sys.argv[1])\n"
    "ms = [step_metrics(log, s) for s in find_steps(log, 'roll')]\n"
)


def _timed(cmd: list[str], repeat: int) -> tuple[float, float]:
    """Median wall time and median CPU time (user + system of the child) over ``repeat`` runs.

    CPU time is what to compare on a loaded machine: wall time there includes waiting for a core.
    """
    walls, cpus = [], []
    env = dict(os.environ, PYTHONPATH=str(ROOT), MPLBACKEND="Agg")
    for _ in range(repeat):
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        subprocess.run(
            cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env
        )
        walls.append(time.perf_counter() - t0)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpus.append(after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime)
    return statistics.median(walls), statistics.median(cpus)


def _reference(path: Path) -> list[str]:
    ext = path.suffix.lower()
    if ext == ".ulg":
        return [str(BIN / "ulog_info"), str(path)]
    types = (
        "ATTITUDE,ATTITUDE_TARGET,SERVO_OUTPUT_RAW,SET_ATTITUDE_TARGET"
        if ext == ".tlog"
        else "ATT,RATE,RCOU"
    )
    return [sys.executable, str(BIN / "mavlogdump.py"), "--types", types, str(path)]


def _synthetic(folder: Path, minutes: float) -> list[Path]:
    sys.path.insert(0, str(ROOT))
    import numpy as np

    from tests.replay.foreign_fixtures import write_dataflash, write_tlog
    from tests.replay.helpers import roll_flight

    rate = 50.0
    n_steps = max(1, int(minutes * 60 / 4.0))
    steps = tuple(0.1 * (-1) ** k for k in range(n_steps))
    t, ref, roll, rate_col = roll_flight(steps, hold_s=4.0, rate_hz=rate)
    pwm = np.rint(np.clip(1540 + 4000 * (ref - roll), 1000, 2000))
    f = {"t": t + 20.0, "ref": ref, "roll": roll, "rate": rate_col, "pwm": pwm}
    tlog, dbin = folder / "synthetic.tlog", folder / "synthetic.bin"
    write_tlog(tlog, f)
    write_dataflash(dbin, f)
    return [tlog, dbin]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("logs", nargs="*", type=Path)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--minutes", type=float, default=10.0)
    args = ap.parse_args()
    logs = [ROOT / "tests" / "data" / "px4_sample_log_small.ulg", *args.logs]
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        if not args.logs:
            logs += _synthetic(Path(tmp), args.minutes)
        print(f"{platform.node()} {os.cpu_count()} CPUs, load {os.getloadavg()[0]:.2f}")
        for path in logs:
            ours, ours_cpu = _timed([sys.executable, "-c", _COAXGCS, str(path)], args.repeat)
            ref, ref_cpu = _timed(_reference(path), args.repeat)
            row = {
                "log": path.name,
                "bytes": path.stat().st_size,
                "coaxgcs_s": round(ours, 3),
                "coaxgcs_cpu_s": round(ours_cpu, 3),
                "reference": Path(_reference(path)[1 if path.suffix != ".ulg" else 0]).name,
                "reference_s": round(ref, 3),
                "reference_cpu_s": round(ref_cpu, 3),
                "ratio": round(ours / ref, 2),
                "cpu_ratio": round(ours_cpu / ref_cpu, 2),
            }
            results.append(row)
            print(
                f"{path.name:<28} {path.stat().st_size / 1e6:6.2f} MB  coaxgcs {ours:6.2f} s "
                f"(CPU {ours_cpu:5.2f} s)  {row['reference']} {ref:6.2f} s (CPU {ref_cpu:5.2f} s)"
                f"  ratio {ours / ref:4.2f} (CPU {ours_cpu / ref_cpu:4.2f})"
            )
    load = os.getloadavg()[0]
    print(f"load at the end {load:.2f}")
    print(json.dumps({"load_avg_1min": round(load, 2), "repeat": args.repeat, "logs": results}))


if __name__ == "__main__":
    main()
