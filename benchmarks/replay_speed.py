#!/usr/bin/env python3
"""Replay speed: load + step analysis of a one-hour 100 Hz log, memory, and pymavlink's .tlog.

1. Writes a synthetic one-hour flight at 100 Hz through the project's own recorder
   (``coaxgcs.recorder.Recorder``, its default chunking, zstd and float precision: the
   attitude and rates as float32, as MAVLink carries them): ATTITUDE (attitude and rates
   topics), SERVO_OUTPUT_RAW, the session's reference (``/session/reference``) and the
   off-board loop's controller internals (``/offboard/cycle``, every field of its schema),
   with a roll step every 5 s: 1.8 million messages.
2. Times ``replay.load`` + ``replay.analyze(log, "roll")`` in a fresh process, ``--repeat``
   times (median reported, with the process's CPU time on all its threads, which a loaded
   machine does not inflate as much as the wall time), and reports that process's peak RSS
   growth (peak RSS minus RSS after the imports) over the file size.
3. Writes the equivalent ``.tlog`` (ATTITUDE, SERVO_OUTPUT_RAW and the ground's
   SET_ATTITUDE_TARGET as the reference, 8-byte timestamp + frame; MAVLink has no message for
   the controller internals) and times pymavlink reading it as a user would
   (``mavutil.mavlogfile`` + ``recv_match`` into per-field lists), for ``--tlog-minutes`` of
   flight, scaled linearly to one hour (its cost is per message).

``--mcap FILE`` keeps the hour's log (written there when missing, reused otherwise: writing it
takes about a minute). ``--baseline DIR`` (a tree of another revision, e.g. ``git archive``
of the previous commit) times that tree's ``replay`` on the log that tree's own recorder
writes (``--baseline-mcap FILE``, written by a child process importing that tree when
missing: the encoding is part of what changes between revisions), its runs alternating with
this tree's, so that before and after see the same load; each tree's memory ratio is over its
own file's size. The 1-minute load average
(``os.getloadavg``, as ``uptime`` shows it) is printed at the start and at the end.

The last line is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

RATE_HZ = 100
STEP_EVERY_S = 5.0
#: Messages written per 100 Hz sample (attitude, rates, servos, reference, off-board cycle).
MESSAGES_PER_SAMPLE = 5


def _signals(n: int) -> dict[str, list[float]]:
    import numpy as np
    from scipy import signal

    t = np.arange(n) / RATE_HZ
    level = np.where((np.floor(t / STEP_EVERY_S) % 2) == 1, 0.1, -0.1)
    level[t < STEP_EVERY_S] = 0.0
    _, roll, _ = signal.lsim(([64.0], [1.0, 8.0, 64.0]), level, t)
    roll = np.asarray(roll) + 0.001 * np.random.default_rng(0).standard_normal(n)
    rate = np.gradient(roll, t)
    # ATTITUDE carries float32: the link records the float32 values pymavlink decodes.
    roll = roll.astype(np.float32).astype(np.float64)
    rate = rate.astype(np.float32).astype(np.float64)
    pwm = np.clip(1540 + 4000 * (level - roll), 1000, 2000)
    return {
        "t": t.tolist(),
        "ref": level.tolist(),
        "roll": roll.tolist(),
        "rate": rate.tolist(),
        "pwm": pwm.tolist(),
    }


def write_mcap(path: Path, seconds: float) -> int:
    """The synthetic flight through the recorder; returns the number of messages."""
    from coaxgcs.recorder import Recorder
    from coaxgcs.session.topics import OFFBOARD_CYCLE, REFERENCE
    from replay import schema

    n = int(seconds * RATE_HZ)
    s = _signals(n)
    boot_ns = 1_765_000_000 * 10**9
    cycle_types = {f: OFFBOARD_CYCLE.schema["properties"][f]["type"] for f in OFFBOARD_CYCLE.fields}
    cycle_numbers = [f for f, t in cycle_types.items() if t not in ("string", "integer")]
    cycle_integers = [f for f, t in cycle_types.items() if t == "integer"]
    count = 0
    with Recorder(path) as rec:
        rec.register_topic(REFERENCE)
        rec.register_topic(OFFBOARD_CYCLE)
        for k in range(n):
            vt = 30.0 + s["t"][k]
            ns = boot_ns + int((vt + 0.004) * 1e9)
            roll, rate, pwm, ref = s["roll"][k], s["rate"][k], s["pwm"][k], s["ref"][k]
            rec.write(
                schema.ATTITUDE.topic,
                ns,
                {"vehicle_time_s": vt, "roll_rad": roll, "pitch_rad": 0.001, "yaw_rad": 0.002},
            )
            rec.write(
                schema.RATES.topic,
                ns,
                {"vehicle_time_s": vt, "p_rad_s": rate, "q_rad_s": 0.0, "r_rad_s": 0.0},
            )
            servo = {"vehicle_time_s": vt, "port": 0, "servo1_us": pwm}
            servo.update({f"servo{i}_us": 1540.0 if i < 5 else 0.0 for i in range(2, 17)})
            rec.write(schema.SERVO_OUTPUT.topic, ns, servo)
            rec.write(
                REFERENCE.topic,
                ns,
                {
                    "vehicle_time_s": vt,
                    "run_time_s": s["t"][k],
                    "roll_rad": ref,
                    "pitch_rad": 0.0,
                    "yaw_rad": 0.0,
                },
            )
            cycle: dict[str, object] = {
                f: roll * 0.5 + 0.01 * j for j, f in enumerate(cycle_numbers)
            }
            cycle.update(dict.fromkeys(cycle_integers, 1))  # sent, ok: integers by the schema
            cycle.update(
                vehicle_time_s=vt,
                reason="",
                status="solved",
                expected_p_rad_s=rate,
                expected_pwm_roll_us=pwm,
            )
            rec.write(OFFBOARD_CYCLE.topic, ns, cycle)
            count += MESSAGES_PER_SAMPLE
            if k % 2000 == 0:
                while rec.stats().queued > 50_000:  # never let the recorder drop
                    time.sleep(0.01)
        stats = rec.close()
    if stats.dropped:
        raise SystemExit(f"the recorder dropped {stats.dropped} records")
    return count


def write_tlog(path: Path, seconds: float) -> int:
    """The equivalent telemetry log; returns the number of frames."""
    from coaxgcs.wire.codec import mavlink

    n = int(seconds * RATE_HZ)
    s = _signals(n)
    vehicle = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    ground = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    boot = 1_765_000_000.0
    with path.open("wb") as out:
        for k in range(n):
            vt = 30.0 + s["t"][k]
            ms = int(vt * 1000)
            stamp = struct.pack(">Q", int((boot + vt + 0.004) * 1e6))
            half = s["ref"][k] / 2
            q = [math.cos(half), math.sin(half), 0.0, 0.0]
            out.write(stamp)
            out.write(
                mavlink.MAVLink_set_attitude_target_message(ms, 1, 1, 7, q, 0, 0, 0, 0.5).pack(
                    ground
                )
            )
            out.write(stamp)
            out.write(
                mavlink.MAVLink_attitude_message(
                    ms, s["roll"][k], 0.001, 0.002, s["rate"][k], 0.0, 0.0
                ).pack(vehicle)
            )
            servos = [int(s["pwm"][k]), 1540, 1540, 1540] + [0] * 12
            out.write(stamp)
            out.write(
                mavlink.MAVLink_servo_output_raw_message(int(vt * 1e6), 0, *servos).pack(vehicle)
            )
    return 3 * n


def child_write(path: str, seconds: float) -> None:
    """In a fresh process (another tree's packages first on the path): write the log."""
    import coaxgcs

    messages = write_mcap(Path(path), seconds)
    print(json.dumps({"messages": messages, "coaxgcs_from": coaxgcs.__file__}))


def _peak_rss() -> int:
    """This process's peak RSS in bytes: ``VmHWM``, the high-water mark of its own memory
    map. ``getrusage``'s ``ru_maxrss`` survives ``fork`` + ``exec``: a child started by a
    parent that had just written the hour's log (about 250 MB resident) reported the parent's
    RSS as its own peak (measured: 213 against 154 MB of growth for the same load)."""
    import resource

    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # kB on Linux


def child_load(path: str) -> None:
    """In a fresh process: time load + analysis, measure peak RSS growth; print JSON."""
    import psutil

    import replay
    from replay.metrics import analyze

    base = psutil.Process().memory_info().rss
    c0 = time.process_time()
    t0 = time.perf_counter()
    log = replay.load(path)
    t1 = time.perf_counter()
    ms = analyze(log, "roll")
    t2 = time.perf_counter()
    cpu = time.process_time() - c0
    peak = _peak_rss()
    print(
        json.dumps(
            {
                "load_s": t1 - t0,
                "analyze_s": t2 - t1,
                "cpu_s": cpu,
                "steps": len(ms),
                "samples": len(log),
                "peak_rss_growth_bytes": peak - base,
                "rss_after_imports_bytes": base,
                "replay_from": str(Path(replay.__file__).resolve().parent),
            }
        )
    )


def child_pymavlink(path: str) -> None:
    """In a fresh process: pymavlink reading the .tlog into per-field lists; print JSON."""
    os.environ["MAVLINK20"] = "1"
    from pymavlink import mavutil

    t0 = time.perf_counter()
    mlog = mavutil.mavlogfile(path, robust_parsing=True)
    fields: dict[str, dict[str, list[float]]] = {}
    n = 0
    while True:
        m = mlog.recv_match()
        if m is None:
            break
        cols = fields.setdefault(m.get_type(), {})
        for k, v in m.to_dict().items():
            if isinstance(v, int | float):
                cols.setdefault(k, []).append(v)
        n += 1
    print(json.dumps({"read_s": time.perf_counter() - t0, "messages": n}))


def _child(kind: str, path: Path, tree: Path | None = None) -> dict[str, float]:
    env = dict(os.environ)
    if tree is not None:  # that tree's packages shadow this one's (an editable install)
        env["PYTHONPATH"] = str(tree)
    out = subprocess.run(
        [sys.executable, __file__, f"--child-{kind}", str(path)],
        check=True,
        capture_output=True,
        text=True,
        env=env,
    )
    raw: dict[str, Any] = json.loads(out.stdout.strip().splitlines()[-1])
    if kind == "load":
        # A tree without its own replay package (or a path typo) would time this tree's.
        want = (tree if tree is not None else Path(__file__).resolve().parents[1]).resolve()
        got = Path(raw.pop("replay_from"))
        if not got.is_relative_to(want):
            raise SystemExit(f"the child for {want} imported replay from {got}")
    result: dict[str, float] = raw
    return result


def _summary(runs: list[dict[str, float]], size: int, hours: float) -> dict[str, float]:
    """Medians over ``runs``, per hour of flight; the RSS growth over the file size."""
    wall = statistics.median(r["load_s"] + r["analyze_s"] for r in runs)
    cpu = statistics.median(r["cpu_s"] for r in runs)
    rss = statistics.median(r["peak_rss_growth_bytes"] for r in runs)
    return {
        "load_analyze_s_1h": round(wall / hours, 3),
        "load_analyze_cpu_s_1h": round(cpu / hours, 3),
        "peak_rss_over_file_size": round(rss / size, 3),
    }


def _message_count(path: Path) -> int:
    """Messages in a finished MCAP file, from its summary's statistics."""
    from mcap.reader import make_reader

    with path.open("rb") as f:
        summary = make_reader(f).get_summary()
    if summary is None or summary.statistics is None:
        raise SystemExit(f"{path}: no statistics in its summary; delete it to write it again")
    return int(summary.statistics.message_count)


def _log(mcap: Path, seconds: float, tree: Path | None) -> int:
    """The hour's log at ``mcap``: reused when present (and of that length), else written by
    ``tree``'s recorder (None: this tree's, in this process); its message count."""
    expected = MESSAGES_PER_SAMPLE * int(seconds * RATE_HZ)
    if mcap.exists():
        messages = _message_count(mcap)
        if messages != expected:  # its per-hour figures would be scaled by the wrong length
            raise SystemExit(
                f"{mcap}: {messages} messages, {expected} expected for --seconds "
                f"{seconds:g}; delete it to write it again"
            )
        print(f"reusing {mcap}: {messages} messages")
        return messages
    t0 = time.perf_counter()
    if tree is None:
        messages = write_mcap(mcap, seconds)
    else:
        env = dict(os.environ, PYTHONPATH=str(tree))
        out = subprocess.run(
            [sys.executable, __file__, "--child-write", str(mcap), "--seconds", str(seconds)],
            check=True,
            capture_output=True,
            text=True,
            env=env,
        )
        raw = json.loads(out.stdout.strip().splitlines()[-1])
        if not Path(raw["coaxgcs_from"]).resolve().is_relative_to(tree.resolve()):
            raise SystemExit(f"the writer for {tree} imported coaxgcs from {raw['coaxgcs_from']}")
        messages = int(raw["messages"])
    print(
        f"wrote {messages} messages ({seconds:.0f} s at {RATE_HZ} Hz) through the "
        f"{'baseline' if tree else 'current'} recorder in {time.perf_counter() - t0:.1f} s"
    )
    return messages


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=3600.0, help="flight length (1 h)")
    parser.add_argument("--repeat", type=int, default=3, help="load+analyze repetitions")
    parser.add_argument("--tlog-minutes", type=float, default=10.0, help="pymavlink sample")
    parser.add_argument("--mcap", type=Path, help="the hour's log: reused if present, else kept")
    parser.add_argument("--baseline", type=Path, help="another revision's tree, timed alongside")
    parser.add_argument(
        "--baseline-mcap", type=Path, help="the baseline tree's log: reused if present, else kept"
    )
    parser.add_argument("--child-load", help=argparse.SUPPRESS)
    parser.add_argument("--child-write", help=argparse.SUPPRESS)
    parser.add_argument("--child-pymavlink", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child_load:
        child_load(args.child_load)
        return 0
    if args.child_pymavlink:
        child_pymavlink(args.child_pymavlink)
        return 0
    if args.child_write:
        child_write(args.child_write, args.seconds)
        return 0

    hours = args.seconds / 3600.0
    load_start = os.getloadavg()
    print(f"load average at start: {load_start[0]:.2f} {load_start[1]:.2f} {load_start[2]:.2f}")
    with tempfile.TemporaryDirectory(prefix="replay-bench-") as tmp:
        mcap = args.mcap or Path(tmp) / "hour.mcap"
        messages = _log(mcap, args.seconds, None)
        trees: dict[str, Path | None] = {"current": None}
        files = {"current": mcap}
        if args.baseline is not None:
            trees = {"baseline": args.baseline, "current": None}
            files["baseline"] = args.baseline_mcap or Path(tmp) / "baseline-hour.mcap"
            _log(files["baseline"], args.seconds, args.baseline)
        sizes = {name: f.stat().st_size for name, f in files.items()}
        size = sizes["current"]
        for name, f in files.items():
            print(f"{name}: {f}: {sizes[name] / 1e6:.1f} MB")
        runs: dict[str, list[dict[str, float]]] = {name: [] for name in trees}
        for _ in range(args.repeat):
            for name, tree in trees.items():
                r = _child("load", files[name], tree)
                runs[name].append(r)
                print(
                    f"  {name}: load {r['load_s']:.2f} s + analyze {r['analyze_s']:.2f} s "
                    f"({r['steps']:.0f} steps, {r['samples']:.0f} samples; CPU {r['cpu_s']:.2f} s "
                    f"on all threads), peak RSS growth {r['peak_rss_growth_bytes'] / 1e6:.0f} MB "
                    f"({r['peak_rss_growth_bytes'] / sizes[name]:.2f}x the file); "
                    f"load average {os.getloadavg()[0]:.2f}"
                )
        figures = {name: _summary(rs, sizes[name], hours) for name, rs in runs.items()}
        for name, fig in figures.items():
            print(
                f"{name}: median wall {fig['load_analyze_s_1h']:.2f} s, CPU "
                f"{fig['load_analyze_cpu_s_1h']:.2f} s, peak RSS "
                f"{fig['peak_rss_over_file_size']:.2f}x the file ({args.repeat} runs)"
            )
        per_hour = figures["current"]["load_analyze_s_1h"]

        tlog = Path(tmp) / "sample.tlog"
        tlog_seconds = min(args.seconds, args.tlog_minutes * 60.0)
        frames = write_tlog(tlog, tlog_seconds)
        pm = _child("pymavlink", tlog)
        pm_hour = pm["read_s"] * (3600.0 / tlog_seconds)
        print(
            f"pymavlink read {pm['messages']:.0f} of {frames} frames ({tlog_seconds:.0f} s of "
            f"flight, {tlog.stat().st_size / 1e6:.1f} MB) in {pm['read_s']:.2f} s: "
            f"{pm_hour:.1f} s per hour of flight"
        )
    load_end = os.getloadavg()
    print(f"load average at end: {load_end[0]:.2f} {load_end[1]:.2f} {load_end[2]:.2f}")
    result: dict[str, object] = {
        **figures["current"],
        "load_average_1min_start": round(load_start[0], 2),
        "load_average_1min": round(load_end[0], 2),
        "speedup_vs_pymavlink_tlog": round(pm_hour / per_hour, 2),
        "mcap_bytes": size,
        "messages": messages,
        "pymavlink_tlog_s_1h": round(pm_hour, 2),
        "pymavlink_sample_s": tlog_seconds,
        "repeats": args.repeat,
        "machine": f"{platform.machine()} {os.cpu_count()} cpu, {platform.python_version()}",
        "date": time.strftime("%Y-%m-%d %H:%M", time.gmtime()),
    }
    if "baseline" in figures:
        result["baseline"] = {**figures["baseline"], "mcap_bytes": sizes["baseline"]}
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
