"""The off-board loop against the SITL: telemetry-to-command latency and missed cycles.

For each telemetry rate (100 Hz and 250 Hz ATTITUDE), the SITL runs at 1x and a roll-step card
is flown off-board with the ESO + MPC stepping on *every* ATTITUDE sample (its sample time set
to the telemetry period: the hardest case; the shipped configuration steps at 20 Hz). From the
log's ``/offboard/cycle`` records:

- latency: the sample's receive time to the command being ready to send (p50, p99, max);
- missed cycles: control instants whose command was not sent (stale, guarded), came later than
  one period after its sample, or never ran (a hole in the vehicle-time grid), over all
  instants of the run;
- wire latency: from the log's ``/mavlink/raw`` times, the ATTITUDE frame's read to its
  SET_ACTUATOR_CONTROL_TARGET's write (p50, p99), matched by the command's ``time_usec``.
  This one does not depend on where the loop starts its own clock: the loop's ``latency_s``
  counted from the listener's call until f4c494e, from the frame's read since, so only the
  wire latency compares trees of both kinds (``benchmarks/offboard_ab.py``). "missed on the
  wire" counts as missed, besides the unsent commands and the holes, every command written more
  than one period after its sample's read (before f4c494e's successor such a command was sent,
  and counted sent, however late);
- CPU: ms per second of the run of the link thread, the recorder's writer and the SITL.

Prints a table per rate (and the preflight ``loop_timing`` check's measurement and verdict,
which the benchmark does not enforce: it measures the loop at rates a loaded machine should not
fly), then one JSON line (the last line). Target: p99 <= 2 ms at 250 Hz and no missed cycles.
The SITL's off-board timeout is 300 ms here, as in ``coaxgcs demo``.
"""

from __future__ import annotations

import argparse
import base64
import dataclasses
import json
import os
import platform
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np

from coaxgcs.config import CONFIG_DIR, from_mapping, load_airframe, load_controller
from coaxgcs.recorder.repair import read_messages
from coaxgcs.session.card import StepCard
from coaxgcs.session.flight import FlightSetup, fly
from coaxgcs.sitl.launcher import SitlProcess
from replay.schema import MAVLINK_RAW, OFFBOARD_CYCLE

RATES_HZ = (100.0, 250.0)
RUN_S = 8.0


def bench_card(rate_hz: float) -> StepCard:
    """Small roll steps (the MPC at a 4 ms period has a short horizon), ``RUN_S`` long."""
    steps = [{"kind": "step", "angle_deg": a, "duration_s": 1.0} for a in (3, 0, -3, 0) * 2]
    return from_mapping(
        StepCard,
        {
            "name": f"bench-{rate_hz:g}hz",
            "telemetry_rate_hz": rate_hz,
            "settle_s": 0.5,
            "limits": {"max_link_silence_s": 0.3},
            "roll": steps,
        },
    )


#: MAVLink 2 message ids: ATTITUDE and SET_ACTUATOR_CONTROL_TARGET; the payload starts at byte 10.
_ATTITUDE_ID, _ACTUATOR_ID, _V2_PAYLOAD = 30, 139, 10


def _frame_bytes(value: Any) -> bytes:
    return bytes(value) if isinstance(value, bytes | bytearray) else base64.b64decode(value)


def wire_latencies_ms(log: Path, vehicle_times_s: set[int]) -> np.ndarray:
    """ATTITUDE read -> its command written (ms), from ``/mavlink/raw``'s log times, for the
    commands answering a sample whose ``time_boot_ms`` is in ``vehicle_times_s``.

    ATTITUDE's first field is ``time_boot_ms`` (uint32), SET_ACTUATOR_CONTROL_TARGET's
    ``time_usec`` (uint64: the sample's time, as the loop sends it); MAVLink 2 trims trailing
    zeros of a payload, hence the padding.
    """
    read_ns: dict[int, int] = {}
    out: list[float] = []
    for _, t_ns, rec in read_messages(log, MAVLINK_RAW.topic):
        frame = _frame_bytes(rec["frame_b64"])
        if len(frame) < _V2_PAYLOAD or frame[0] != 0xFD:
            continue
        payload = frame[_V2_PAYLOAD : _V2_PAYLOAD + frame[1]] + bytes(8)
        if rec["direction"] == "rx" and rec["msg_id"] == _ATTITUDE_ID:
            read_ns.setdefault(int.from_bytes(payload[:4], "little"), t_ns)
        elif rec["direction"] == "tx" and rec["msg_id"] == _ACTUATOR_ID:
            ms = round(int.from_bytes(payload[:8], "little") / 1000)
            if ms in vehicle_times_s and ms in read_ns:
                out.append((t_ns - read_ns[ms]) / 1e6)
    return np.array(out)


class ThreadCpu:
    """CPU seconds of this process's link thread and recorder writer and of the SITL process
    (Linux ``/proc``), sampled every 50 ms while the card flies, so that the CPU spent inside
    the card's run (settling excluded) is known (:meth:`ms_per_s`). Under a shared machine's
    noise, CPU time is the steadier figure of how much work a tree does per message."""

    NAMES = ("mavlink-link", "mcap-recorder")

    def __init__(self, sitl_pid: int) -> None:
        self._sitl = Path(f"/proc/{sitl_pid}/stat")
        self._tick = os.sysconf("SC_CLK_TCK")
        #: (Unix ns, {name: CPU s}) samples; "sitl" for the SITL process.
        self.samples: list[tuple[int, dict[str, float]]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._poll, daemon=True)

    def __enter__(self) -> ThreadCpu:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()

    def _cpu(self, stat: Path) -> float | None:
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except (OSError, IndexError):
            return None
        return (int(fields[11]) + int(fields[12])) / self._tick

    def _poll(self) -> None:
        while not self._stop.wait(0.05):
            now: dict[str, float] = {}
            for t in threading.enumerate():
                if t.name in self.NAMES and t.native_id is not None:
                    cpu = self._cpu(Path(f"/proc/self/task/{t.native_id}/stat"))
                    if cpu is not None:
                        now[t.name] = cpu
            sitl = self._cpu(self._sitl)
            if sitl is not None:
                now["sitl"] = sitl
            self.samples.append((time.time_ns(), now))

    def ms_per_s(self, name: str, start_ns: int, end_ns: int) -> float:
        """CPU ms per wall second of ``name`` between two Unix times (NaN: not sampled)."""
        inside = [(t, c[name]) for t, c in self.samples if start_ns <= t <= end_ns and name in c]
        if len(inside) < 2 or inside[-1][0] == inside[0][0]:
            return float("nan")
        (t0, c0), (t1, c1) = inside[0], inside[-1]
        return 1e3 * (c1 - c0) / ((t1 - t0) / 1e9)


def _measure_loop_timing_without_enforcing() -> None:
    """The benchmark measures the loop at rates a loaded machine should refuse to fly: the
    preflight ``loop_timing`` check still measures and its verdict is printed, but it does not
    stop the benchmark's card."""
    from coaxgcs.session import flight

    check = getattr(flight, "check_loop_timing", None)
    if check is None:  # a tree from before the check (f4c494e): nothing to disable
        return

    def measured_only(*args: Any) -> tuple[bool, str]:
        ok, detail = check(*args)
        return True, f"{'ok' if ok else 'WOULD REFUSE'}: {detail} (not enforced here)"

    flight.check_loop_timing = measured_only  # type: ignore[assignment]


def measure(rate_hz: float, tmp: Path) -> dict[str, Any]:
    """Fly the card at ``rate_hz`` and compute the figures from its log."""
    period = 1.0 / rate_hz
    cfg = load_controller()
    cfg = dataclasses.replace(cfg, sample_time_s=period)
    log = tmp / f"bench-{rate_hz:g}.mcap"
    card = bench_card(rate_hz)
    setup = FlightSetup(card, CONFIG_DIR / "cards", load_airframe(), cfg, log, None, True)
    parm = tmp / "sitl.parm"
    # As the demo: a descheduled benchmark process (or a stalled SITL whose telemetry comes
    # late) must not end the run; 100 ms is two 20 Hz control periods.
    parm.write_text("FS_OFFB_TO_MS 300\n")
    with SitlProcess("udpin:127.0.0.1:0", speedup=1.0, params_file=parm) as sitl:
        proc = sitl._proc  # not .pid: f4c494e's launcher has none (the A/B runs this on it)
        assert proc is not None
        with ThreadCpu(proc.pid) as cpu:
            result = fly(sitl.gcs_link, setup)
    timing = next((d for name, _, d in result.checks if name == "loop_timing"), "not run")
    print(f"{rate_hz:5.0f} Hz: preflight loop_timing: {timing}", flush=True)
    logged = [(t, rec) for _, t, rec in read_messages(log, OFFBOARD_CYCLE.topic)]
    cycles = [rec for _, rec in logged]
    run = [c for c in cycles if c["run_time_s"] >= card.settle_s]
    run_ns = [t for t, c in logged if c["run_time_s"] >= card.settle_s]
    if not run:  # refused before flying (the loop_timing check under this load), or aborted
        print(f"{rate_hz:5.0f} Hz: no cycles flown: {result.outcome}: {result.reason}")
        nan = float("nan")
        return {"rate_hz": rate_hz, "outcome_completed": 0.0, "cycles": 0.0,
                "latency_ms_p50": nan, "latency_ms_p99": nan, "latency_ms_max": nan,
                "solve_ms_p50": nan, "late": nan, "unsent": nan, "holes": nan,
                "missed_share": nan, "wire_ms_p50": nan, "wire_ms_p99": nan, "wire_missed": nan,
                "link_cpu_ms_per_s": nan, "recorder_cpu_ms_per_s": nan,
                "sitl_cpu_ms_per_s": nan, "reason": result.reason}  # fmt: skip
    lat = np.array([c["latency_s"] for c in run]) * 1e3
    vt = np.array([c["vehicle_time_s"] for c in run])
    holes = int(np.sum(np.maximum(np.round(np.diff(vt) / period) - 1, 0)))
    late_mask = lat > period * 1e3
    unsent_mask = np.array([not c["sent"] for c in run], dtype=bool)
    late, unsent = int(late_mask.sum()), int(unsent_mask.sum())
    instants = len(run) + holes
    missed = int((late_mask | unsent_mask).sum()) + holes  # a late command is also held back
    wire = wire_latencies_ms(log, {round(c["vehicle_time_s"] * 1000) for c in run if c["sent"]})
    wire_late = int((wire > period * 1e3).sum())
    if not wire.size:
        wire = np.array([float("nan")])
    return {
        "rate_hz": rate_hz,
        "outcome_completed": float(result.outcome == "completed"),
        "cycles": float(len(run)),
        "latency_ms_p50": float(np.percentile(lat, 50)),
        "latency_ms_p99": float(np.percentile(lat, 99)),
        "latency_ms_max": float(lat.max()),
        "solve_ms_p50": float(np.median([c["solve_time_s"] for c in run]) * 1e3),
        "late": float(late),
        "unsent": float(unsent),
        "holes": float(holes),
        "missed_share": missed / instants if instants else float("nan"),
        "wire_ms_p50": float(np.percentile(wire, 50)),
        "wire_ms_p99": float(np.percentile(wire, 99)),
        "wire_missed": (int(unsent_mask.sum()) + wire_late + holes) / instants
        if instants
        else float("nan"),
        "link_cpu_ms_per_s": cpu.ms_per_s("mavlink-link", run_ns[0], run_ns[-1]),
        "recorder_cpu_ms_per_s": cpu.ms_per_s("mcap-recorder", run_ns[0], run_ns[-1]),
        "sitl_cpu_ms_per_s": cpu.ms_per_s("sitl", run_ns[0], run_ns[-1]),
        "reason": result.reason,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rate", type=float, action="append", choices=RATES_HZ,
                        help="telemetry rate in Hz (repeatable; default both)")  # fmt: skip
    args = parser.parse_args(argv)
    import coaxgcs

    _measure_loop_timing_without_enforcing()
    print(f"off-board loop benchmark, {time.strftime('%Y-%m-%d %H:%M')} on {platform.machine()} "
          f"({os.cpu_count()} cores), Python {platform.python_version()}, coaxgcs from "
          f"{Path(coaxgcs.__file__).parent.parent}")  # fmt: skip
    out: dict[str, Any] = {}
    with tempfile.TemporaryDirectory(prefix="coaxgcs-bench-") as tmp:
        for rate in args.rate or RATES_HZ:
            r = measure(rate, Path(tmp))
            print(
                f"{rate:5.0f} Hz: {r['cycles']:.0f} cycles, latency p50 {r['latency_ms_p50']:.2f} "
                f"ms, p99 {r['latency_ms_p99']:.2f} ms, max {r['latency_ms_max']:.1f} ms, solve "
                f"p50 {r['solve_ms_p50']:.2f} ms; wire p50 {r['wire_ms_p50']:.2f} ms, p99 "
                f"{r['wire_ms_p99']:.2f} ms, missed {r['wire_missed'] * 100:.2f} %; "
                f"CPU ms/s link {r['link_cpu_ms_per_s']:.0f}, recorder "
                f"{r['recorder_cpu_ms_per_s']:.0f}, SITL {r['sitl_cpu_ms_per_s']:.0f}; "
                f"missed {r['missed_share'] * 100:.2f} % "
                f"(late {r['late']:.0f}, unsent {r['unsent']:.0f}, holes {r['holes']:.0f}); "
                f"card {'completed' if r['outcome_completed'] else 'ABORTED: ' + r['reason']}",
                flush=True,
            )
            tag = f"{rate:.0f}hz"
            out[f"latency_ms_p50_{tag}"] = round(r["latency_ms_p50"], 3)
            out[f"latency_ms_p99_{tag}"] = round(r["latency_ms_p99"], 3)
            out[f"wire_ms_p50_{tag}"] = round(r["wire_ms_p50"], 3)
            out[f"wire_ms_p99_{tag}"] = round(r["wire_ms_p99"], 3)
            out[f"wire_missed_{tag}"] = round(r["wire_missed"], 5)
            out[f"missed_cycles_{tag}"] = round(r["missed_share"], 5)
            for fig in ("link_cpu_ms_per_s", "recorder_cpu_ms_per_s", "sitl_cpu_ms_per_s"):
                out[f"{fig}_{tag}"] = round(r[fig], 1)
    out["coaxgcs"] = str(Path(coaxgcs.__file__).parent.parent)
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
