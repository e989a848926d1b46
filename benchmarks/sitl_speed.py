"""SITL speed: real-time factor flat out, and ATTITUDE timing jitter at 1x.

Both runs use a real SITL subprocess on loopback UDP, armed in ONBOARD_ATTITUDE with the on-board
ESO+MPC at 100 Hz tracking a 0.2 rad roll step, and ATTITUDE, SERVO_OUTPUT_RAW, ATTITUDE_TARGET
and DEBUG_FLOAT_ARRAY streaming at 100 Hz each.

- realtime factor: ``--speedup 0``; simulated seconds (ATTITUDE ``time_boot_ms``) per wall second
  over a window. Also measured in process (the vehicle alone, no socket) for comparison.
- jitter: ``--speedup 1``; the arrival times of ATTITUDE at a raw UDP socket; jitter is
  ``|interval - 10 ms|``.

Usage: ``python benchmarks/sitl_speed.py [--window-s 8]``. The last line is JSON.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import socket
import time
from typing import Any

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np
import psutil

from coaxgcs.sitl.launcher import SitlProcess
from coaxgcs.wire.codec import mavlink, quaternion_from_euler

STREAMS = (30, 36, 83, 350)  # ATTITUDE, SERVO_OUTPUT_RAW, ATTITUDE_TARGET, DEBUG_FLOAT_ARRAY


class RawGcs:
    """A UDP ground station on a bare socket: receive timestamps are taken at ``recv``."""

    def __init__(self, port: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        self.sock.settimeout(0.5)
        self.peer = ("127.0.0.1", port)
        self.mav = mavlink.MAVLink(None, 255, 190)
        self.mav.robust_parsing = True

    def send(self, msg: Any) -> None:
        self.sock.sendto(msg.pack(self.mav), self.peer)
        self.mav.seq = (self.mav.seq + 1) % 256

    def command(self, cmd: int, *p: float) -> None:
        params = [float(x) for x in p] + [0.0] * (7 - len(p))
        self.send(mavlink.MAVLink_command_long_message(1, 1, cmd, 0, *params))

    def recv(self) -> tuple[float, list[Any]]:
        """The receive time and the decoded ATTITUDE in the next datagram (others skipped)."""
        try:
            data = self.sock.recv(65536)
        except TimeoutError:
            return time.perf_counter(), []
        t = time.perf_counter()
        # Decode only ATTITUDE (MAVLink 2 message id in bytes 7..9): this process shares the
        # machine with the SITL, and decoding every frame would slow the SITL it measures.
        if data[:1] != b"\xfd" or data[7:10] != b"\x1e\x00\x00":
            return t, []
        return t, self.mav.parse_buffer(data) or []

    def start_flight(self) -> None:
        """Streams at 100 Hz, arm, roll step; sent twice, UDP may drop."""
        for _ in range(2):
            for mid in STREAMS:
                self.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mid, 10_000)
            self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
            q = quaternion_from_euler(0.2, 0.0, 0.0)
            self.send(mavlink.MAVLink_set_attitude_target_message(0, 1, 1, 64, q, 0, 0, 0, 0))
            time.sleep(0.05)

    def close(self) -> None:
        self.sock.close()


def _attitudes(gcs: RawGcs, window_s: float) -> list[tuple[float, int]]:
    """(arrival wall time, time_boot_ms) of every ATTITUDE during ``window_s`` of wall time."""
    out: list[tuple[float, int]] = []
    end = time.perf_counter() + window_s
    while time.perf_counter() < end:
        t, msgs = gcs.recv()
        out.extend((t, m.time_boot_ms) for m in msgs if m.get_type() == "ATTITUDE")
    return out


def _cpu_s(proc: psutil.Process) -> float:
    t = proc.cpu_times()
    return float(t.user + t.system)


def realtime_factor(window_s: float) -> dict[str, float]:
    """Flat out: simulated per wall second, and per CPU second of the SITL process (what it
    would reach with a core of its own: the machine is shared)."""
    with SitlProcess("udpin:127.0.0.1:0", speedup=0) as sitl:
        gcs = RawGcs(int(sitl.link.rsplit(":", 1)[1]))
        gcs.start_flight()
        _attitudes(gcs, 1.0)  # warm-up
        proc = psutil.Process(sitl.pid)
        cpu0 = _cpu_s(proc)
        att = _attitudes(gcs, window_s)
        cpu1 = _cpu_s(proc)
        gcs.close()
    (w0, s0), (w1, s1) = att[0], att[-1]
    sim_s = (s1 - s0) / 1000.0
    return {
        "realtime_factor": sim_s / (w1 - w0),
        "realtime_factor_per_cpu_s": sim_s / max(1e-9, cpu1 - cpu0),
        "sim_s": sim_s,
    }


def in_process_factor(sim_s: float) -> float:
    """The vehicle alone (physics, ESO+MPC, telemetry built, not sent)."""
    from coaxgcs.sitl import commands
    from coaxgcs.sitl.config import load_sitl
    from coaxgcs.sitl.vehicle import Vehicle

    v = Vehicle(load_sitl(), seed=0)
    for mid in STREAMS:
        commands.set_interval(v, mid, 10_000)
    commands.arm(v, 1, 0)
    v.reference_rad = (0.2, 0.0, 0.0)
    t0 = time.perf_counter()
    while v.time_s < sim_s:
        v.advance_to(v.time_s + 0.02)
        v.take_outgoing()
    return sim_s / (time.perf_counter() - t0)


def physics_step_us(steps: int = 50_000) -> float:
    """One 1 kHz RK4 physics step with servo dynamics and the fan disturbance, in µs."""
    from coaxgcs.sitl.disturbance import DisturbanceModel, DisturbanceSpec
    from coaxgcs.sitl.plant import Plant
    from controller.params import Actuator

    spec = DisturbanceSpec(mode="fan", constant_rad_s2=(3.0, 0.0, 0.0), gust_std_rad_s2=1.0)
    plant = Plant((0.0768, 0.0775, 0.0361), Actuator(), 1000, DisturbanceModel(spec, 1e-3, 0))
    plant.x, plant.servo_target_Nm = (0.1, 0.05, 0.0, 0.3, -0.2, 0.1), (0.5, -0.2, 0.1)
    t0 = time.perf_counter()
    plant.run(steps, 0.0)
    return (time.perf_counter() - t0) / steps * 1e6


def jitter(window_s: float) -> dict[str, float]:
    with SitlProcess("udpin:127.0.0.1:0", speedup=1) as sitl:
        gcs = RawGcs(int(sitl.link.rsplit(":", 1)[1]))
        gcs.start_flight()
        _attitudes(gcs, 1.0)
        att = _attitudes(gcs, window_s)
        gcs.close()
    arrivals = np.array([t for t, _ in att])
    intervals_ms = np.diff(arrivals) * 1000.0
    jit = np.abs(intervals_ms - 10.0)
    boot = np.array([b for _, b in att], dtype=float)
    return {
        "attitude_rate_hz": (len(att) - 1) / (arrivals[-1] - arrivals[0]),
        "attitude_interval_ms_p50": float(np.percentile(intervals_ms, 50)),
        "attitude_interval_ms_p99": float(np.percentile(intervals_ms, 99)),
        "attitude_interval_jitter_ms_p50": float(np.percentile(jit, 50)),
        "attitude_interval_jitter_ms_p99": float(np.percentile(jit, 99)),
        "attitude_interval_jitter_ms_max": float(jit.max()),
        "vehicle_time_drift_ms": float((boot[-1] - boot[0]) - (arrivals[-1] - arrivals[0]) * 1e3),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--window-s", type=float, default=8.0, help="measurement window, wall s")
    args = parser.parse_args()
    rtf = realtime_factor(args.window_s)
    print(f"realtime factor over UDP (speedup 0): {rtf['realtime_factor']:.1f}x "
          f"({rtf['sim_s']:.1f} sim s in {args.window_s:g} wall s); per CPU second of the SITL "
          f"process: {rtf['realtime_factor_per_cpu_s']:.1f}x")  # fmt: skip
    ip = in_process_factor(20.0)
    print(f"realtime factor in process (no socket): {ip:.1f}x")
    phys = physics_step_us()
    print(f"physics step (RK4, servos, fan gusts): {phys:.2f} µs")
    jt = jitter(args.window_s)
    print(f"ATTITUDE at 1x: {jt['attitude_rate_hz']:.2f} Hz, interval p50 "
          f"{jt['attitude_interval_ms_p50']:.3f} ms, p99 {jt['attitude_interval_ms_p99']:.3f} ms; "
          f"jitter p50 {jt['attitude_interval_jitter_ms_p50']:.3f} ms, "
          f"p99 {jt['attitude_interval_jitter_ms_p99']:.3f} ms, "
          f"max {jt['attitude_interval_jitter_ms_max']:.3f} ms")  # fmt: skip
    result = {
        "realtime_factor": round(rtf["realtime_factor"], 2),
        "realtime_factor_per_cpu_s": round(rtf["realtime_factor_per_cpu_s"], 2),
        "realtime_factor_in_process": round(ip, 2),
        "physics_step_us": round(phys, 3),
        **{k: round(v, 4) for k, v in jt.items()},
        "machine": f"{platform.machine()} {os.cpu_count()} cpu, {platform.python_version()}",
        "load_avg_1min": round(os.getloadavg()[0], 2),
    }
    print(json.dumps(result))


if __name__ == "__main__":
    main()
