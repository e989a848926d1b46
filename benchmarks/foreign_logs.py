#!/usr/bin/env python3
"""Foreign logs: coaxgcs's load + step analysis against the reference parser, side by side.

For each log, in fresh processes, ``--repeat`` times each, the two interleaved (coaxgcs,
reference, coaxgcs, reference, ...: a change of the machine's load hits both alike; medians
reported):

- coaxgcs: ``replay.load(path)`` then ``find_steps`` + ``step_metrics`` on roll (what
  ``coaxgcs replay`` does before drawing), from the interpreter's start;
- the reference tool a user already has, on the same file: pyulog's ``ulog_info`` for a
  ``.ulg``, pymavlink's ``mavlogdump.py --types ...`` (the types coaxgcs reads) for ``.tlog``
  and ``.bin``, output to /dev/null.

Logs: the real logs kept in ``tests/data`` (PX4's ``.ulg``, a pilot-flown ArduCopter's
``.tlog``, an APM:Copter 3.3 and an ArduPlane 4.2 ``.bin``, this project's ArduCopter SITL
``.BIN``) and any given on the command line; without arguments a ``.tlog`` and a ``.bin`` of
``--minutes`` of flight are also written with the test writers (synthetic, ArduPilot's
layouts; ``--no-synthetic`` leaves them out). The ratio is coaxgcs / reference (the issue's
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

from replay.foreign import TLOG_TYPES

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
REAL_LOGS = [
    ROOT / "tests" / "data" / name
    for name in (
        "px4_sample_log_small.ulg",
        "dronekit-python_flight.tlog",
        "dronekit-la-testdata_log171.bin",
        "PyFlightCoach-FlightData_pilot_0004.BIN",
        "ardupilot/figure9-onboard.BIN",
    )
]

_COAXGCS = (
    "import sys\n"
    "from replay import load\n"
    "from replay.metrics import step_metrics\n"
    "from replay.steps import find_steps\n"
    "log = load(sys.argv[1])\n"
    "ms = [step_metrics(log, s) for s in find_steps(log, 'roll')]\n"
)


def _once(cmd: list[str]) -> tuple[float, float]:
    """Wall time and CPU time (user + system of the child) of one run of ``cmd``.

    CPU time is what to compare on a loaded machine: wall time there includes waiting for a core.
    """
    env = dict(os.environ, PYTHONPATH=str(ROOT), MPLBACKEND="Agg")
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime


def _interleaved(
    a: list[str], b: list[str], repeat: int
) -> tuple[tuple[float, float], tuple[float, float]]:
    """Median (wall, CPU) of ``a`` and of ``b`` over ``repeat`` runs each, run a, b, a, b ..."""
    runs: dict[int, list[tuple[float, float]]] = {0: [], 1: []}
    for _ in range(repeat):
        for k, cmd in enumerate((a, b)):
            runs[k].append(_once(cmd))

    def med(rs: list[tuple[float, float]]) -> tuple[float, float]:
        return statistics.median(r[0] for r in rs), statistics.median(r[1] for r in rs)

    return med(runs[0]), med(runs[1])


def _reference(path: Path) -> list[str]:
    ext = path.suffix.lower()
    if ext == ".ulg":
        return [str(BIN / "ulog_info"), str(path)]
    # Exactly the types replay.foreign reads of each format.
    types = ",".join(TLOG_TYPES) if ext == ".tlog" else "ATT,ANG,RATE,RCOU,PARM"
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
    ap.add_argument("--no-synthetic", action="store_true", help="real logs only")
    args = ap.parse_args()
    logs = [*REAL_LOGS, *args.logs]
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        if not args.logs and not args.no_synthetic:
            logs += _synthetic(Path(tmp), args.minutes)
        print(f"{platform.node()} {os.cpu_count()} CPUs, load {os.getloadavg()[0]:.2f}")
        for path in logs:
            (ours, ours_cpu), (ref, ref_cpu) = _interleaved(
                [sys.executable, "-c", _COAXGCS, str(path)], _reference(path), args.repeat
            )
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
                f"{path.name:<40} {path.stat().st_size / 1e6:6.2f} MB  coaxgcs {ours:6.2f} s "
                f"(CPU {ours_cpu:5.2f} s)  {row['reference']} {ref:6.2f} s (CPU {ref_cpu:5.2f} s)"
                f"  ratio {ours / ref:4.2f} (CPU {ours_cpu / ref_cpu:4.2f})"
            )
    load = os.getloadavg()[0]
    print(f"load at the end {load:.2f}")
    print(json.dumps({"load_avg_1min": round(load, 2), "repeat": args.repeat, "logs": results}))


if __name__ == "__main__":
    main()
