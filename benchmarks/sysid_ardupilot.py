"""Rate-level system identification of ArduPilot's coax SITL (issue 16, item 4).

    .venv/bin/python benchmarks/sysid_ardupilot.py [--arducopter PATH] [--work DIR]

Starts ``arducopter --model coaxcopter`` (ArduPilot's own defaults for the coax frame), arms in
GUIDED, takes off to 15 m, then commands body rates with SET_ATTITUDE_TARGET (attitude ignored,
climb rate zero): three roll-rate chirps 0.3-8 Hz of ±40 deg/s, 12 s each, then a 3-2-1-1 of
±0.6 rad/s (0.25 s unit). Lands, and identifies the roll rate loop ``K e^(-s tau)/(T s + 1)``
from the dataflash log's RATE messages (RDes -> R; 400 Hz, taken at 100 Hz) with
``replay.sysid``: fitted on the window of the three chirps, checked on the held-out 3-2-1-1
(VAF; the goal is 80 %). RATE is read here rather than through ``replay.load``: that puts
every column on ATT's time grid, which ArduPilot logs at 10 Hz.

The flight is wall time: about two minutes (40 s of it the EKF getting a position).
"""

from __future__ import annotations

import argparse
import math
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pymavlink import DFReader, mavutil  # noqa: E402

from replay.flightlog import FlightLog  # noqa: E402
from replay.sysid import identify  # noqa: E402
from replay.sysid.identify import time_check  # noqa: E402
from replay.sysid.segments import window_segment  # noqa: E402
from replay.sysid.signals import input_samples, segment_signals  # noqa: E402

AP = Path("/work/ardupilot")
CHIRP = (0.3, 8.0, 12.0, math.radians(40.0))  # start Hz, end Hz, duration s, amplitude rad/s
UNIT_S, STEP_RAD_S = 0.25, 0.6
PATTERN = ((3, 1.0), (2, -1.0), (1, 1.0), (1, -1.0))


def fly(binary: Path, work: Path) -> tuple[Path, tuple[float, float], tuple[float, float]]:
    """Fly the maneuvers; the log and the chirp and 3-2-1-1 windows in seconds of wall time
    from the first command (mapped to the log afterwards)."""
    dp = binary.parents[3] / "Tools" / "autotest" / "default_params"
    defaults = ",".join(
        str(dp / f) for f in ("copter.parm", "copter-single.parm", "copter-coax.parm")
    )
    with (work / "arducopter.out").open("w") as out:
        proc = subprocess.Popen(
            [
                str(binary),
                "--model",
                "coaxcopter",
                "--speedup",
                "1",
                "--defaults",
                defaults,
                "-I0",
                "--home",
                "-35.363261,149.165230,584,353",
                "-w",
            ],
            cwd=work,
            stdout=out,
            stderr=subprocess.STDOUT,
        )
        try:
            return _fly(work)
        finally:
            proc.terminate()
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                proc.kill()


def _fly(work: Path) -> tuple[Path, tuple[float, float], tuple[float, float]]:
    m = None
    for _ in range(60):
        try:
            m = mavutil.mavlink_connection("tcp:127.0.0.1:5760", source_system=255)
            break
        except OSError:
            time.sleep(1.0)
    if m is None:
        raise SystemExit("arducopter: no MAVLink on tcp:127.0.0.1:5760")
    m.wait_heartbeat(timeout=60)
    for name, value in (
        ("ARMING_CHECK", 0),
        ("LOG_DISARMED", 0),
        ("LOG_BITMASK", 176127),
        ("FS_THR_ENABLE", 0),
        ("FS_GCS_ENABLE", 0),
    ):
        m.mav.param_set_send(
            m.target_system,
            m.target_component,
            name.encode(),
            float(value),
            mavutil.mavlink.MAV_PARAM_TYPE_REAL32,
        )
        time.sleep(0.1)
    m.mav.request_data_stream_send(
        m.target_system, m.target_component, mavutil.mavlink.MAV_DATA_STREAM_ALL, 10, 1
    )
    deadline = time.monotonic() + 180
    armed = False
    while not armed and time.monotonic() < deadline:  # until the EKF has a position
        m.set_mode("GUIDED")
        m.mav.command_long_send(
            m.target_system,
            m.target_component,
            mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM,
            0,
            1,
            0,
            0,
            0,
            0,
            0,
            0,
        )
        until = time.monotonic() + 3
        while time.monotonic() < until:
            hb = m.recv_match(type="HEARTBEAT", blocking=True, timeout=1)
            if hb is not None and hb.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED:
                armed = True
                break
    if not armed:
        raise SystemExit("arducopter: not armed within 180 s")
    m.mav.command_long_send(
        m.target_system,
        m.target_component,
        mavutil.mavlink.MAV_CMD_NAV_TAKEOFF,
        0,
        0,
        0,
        0,
        0,
        0,
        0,
        15,
    )
    alt, until = 0.0, time.monotonic() + 60
    while alt < 13.0 and time.monotonic() < until:
        g = m.recv_match(type="GLOBAL_POSITION_INT", blocking=True, timeout=2)
        if g is not None:
            alt = g.relative_alt / 1000.0
    time.sleep(3.0)

    def run(fn: Callable[[float], float], duration_s: float) -> None:
        t0 = time.monotonic()
        while (t := time.monotonic() - t0) < duration_s:
            m.mav.set_attitude_target_send(
                0,
                m.target_system,
                m.target_component,
                mavutil.mavlink.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE,
                [1.0, 0.0, 0.0, 0.0],
                fn(t),
                0.0,
                0.0,
                0.5,
            )
            while m.recv_match(blocking=False) is not None:
                pass
            time.sleep(0.02)

    f0, f1, dur, amp = CHIRP
    k = (f1 - f0) / dur

    def chirp(t: float) -> float:
        return amp * math.sin(2 * math.pi * (f0 * t + 0.5 * k * t * t))

    def three211(t: float) -> float:
        s = 0.0
        for n, sign in PATTERN:
            if t < s + n * UNIT_S:
                return sign * STEP_RAD_S
            s += n * UNIT_S
        return 0.0

    start = time.monotonic()
    for _ in range(3):
        run(lambda t: 0.0, 1.0)
        run(chirp, dur)
    chirps = (0.0, time.monotonic() - start)
    run(lambda t: 0.0, 1.0)
    a = time.monotonic() - start
    run(three211, 7 * UNIT_S + 2.0)
    held = (a, time.monotonic() - start)
    run(lambda t: 0.0, 2.0)
    m.set_mode("LAND")
    time.sleep(15.0)
    logs = sorted((work / "logs").glob("*.BIN"))
    if not logs:
        raise SystemExit(f"arducopter wrote no log under {work / 'logs'}")
    return logs[-1], chirps, held


def rate_log(path: Path) -> tuple[FlightLog, float]:
    """RATE at 100 Hz as a FlightLog on ATT's time axis; and when the first command was seen
    (the first |RDes.roll| above 5 deg/s)."""
    r = DFReader.DFReader_binary(str(path))
    rows: list[tuple[float, ...]] = []
    att0: float | None = None
    while (msg := r.recv_match(type=["RATE", "ATT"])) is not None:
        if msg.get_type() == "ATT":
            att0 = msg.TimeUS if att0 is None else att0
        else:
            rows.append((msg.TimeUS, msg.R, msg.P, msg.Y, msg.RDes, msg.PDes, msg.YDes))
    a = np.array(rows, dtype=float)[::4]
    t = (a[:, 0] - (att0 if att0 is not None else a[0, 0])) / 1e6
    nan3 = np.full((len(t), 3), np.nan)
    log = FlightLog(
        path=path,
        source="dataflash",
        t_s=t,
        angle_rad=nan3,
        rate_rad_s=np.radians(a[:, 1:4]),
        reference_rad=nan3,
        target_rad=nan3,
        target_rate_rad_s=np.radians(a[:, 4:7]),
        predicted_rate_rad_s=nan3,
        pwm_us=nan3,
        expected_pwm_us=nan3,
        sample_period_s=0.01,
    )
    on = np.flatnonzero(np.abs(a[:, 4]) > 5.0)
    return log, float(t[on[0]]) if on.size else 0.0


def main() -> int:
    """Fly (or reuse --log), identify, print."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--arducopter", type=Path, default=AP / "build/sitl/bin/arducopter")
    ap.add_argument("--work", type=Path, help="folder for the SITL's files (default: temporary)")
    args = ap.parse_args()
    if not args.arducopter.exists():
        print(f"{args.arducopter}: not there (build ArduPilot's SITL copter first)")
        return 1
    work = args.work or Path(tempfile.mkdtemp(prefix="sysid-ardupilot-"))
    work.mkdir(parents=True, exist_ok=True)
    path, chirps, held = fly(args.arducopter, work)
    log, first = rate_log(path)
    # The first chirp starts 1 s after the first command; its first half-period is below the
    # 5 deg/s threshold for a few ms only.
    t0 = first - 1.0
    fit_w = (t0 + chirps[0] + 0.5, t0 + chirps[1])
    held_w = (t0 + held[0] - 0.3, t0 + held[1])
    res = identify(log, "roll", window=fit_w, input_kind="rate")
    gain, lag, delay = res.fit.params
    inputs = input_samples(log, "roll", "rate", None, (1, 2, 3))
    check = time_check(
        res.fit, segment_signals(log, window_segment(log, "roll", *held_w), inputs, "rate")
    )
    print(
        f"log {path}; fit window {fit_w[0]:.1f}-{fit_w[1]:.1f} s, "
        f"held-out {held_w[0]:.1f}-{held_w[1]:.1f} s"
    )
    print(
        f"roll rate loop: gain {gain:.3f} ± {res.fit.std[0]:.3f}, lag {lag * 1e3:.1f} ± "
        f"{res.fit.std[1] * 1e3:.1f} ms, delay {delay * 1e3:.1f} ± {res.fit.std[2] * 1e3:.1f} ms;"
        f" band {res.fit.band_hz[0]:.2f}-{res.fit.band_hz[1]:.2f} Hz, cost {res.fit.cost:.1f}"
    )
    print(
        f"VAF: fitted chirps {res.vaf_pct:.1f} %, "
        f"held-out 3-2-1-1 {check.vaf_pct:.1f} % (goal 80 %)"
    )
    f = res.response
    for fq in (0.5, 1.0, 2.0, 4.0, 8.0):
        j = int(np.argmin(np.abs(f.f_hz - fq)))
        print(
            f"  {f.f_hz[j]:.2f} Hz: |H| {abs(f.h[j]):.3f}, phase "
            f"{math.degrees(float(np.angle(f.h[j]))):.0f} deg, coherence {f.coherence[j]:.2f}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
