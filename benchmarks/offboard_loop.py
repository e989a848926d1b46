"""The off-board loop against the SITL: telemetry-to-command latency and missed cycles.

For each telemetry rate (100 Hz and 250 Hz ATTITUDE), the SITL runs at 1x and a roll-step card
is flown off-board with the ESO + MPC stepping on *every* ATTITUDE sample (its sample time set
to the telemetry period: the hardest case; the shipped configuration steps at 20 Hz). From the
log's ``/offboard/cycle`` records:

- latency: the sample's receive time to the command being ready to send (p50, p99, max);
- missed cycles: control instants whose command was not sent (stale, guarded), came later than
  one period after its sample, or never ran (a hole in the vehicle-time grid), over all
  instants of the run.

Prints a table per rate (and the preflight ``loop_timing`` check's measurement and verdict,
which the benchmark does not enforce: it measures the loop at rates a loaded machine should not
fly), then one JSON line (the last line). Target: p99 <= 2 ms at 250 Hz and no missed cycles.
The SITL's off-board timeout is 300 ms here, as in ``coaxgcs demo``.
"""

from __future__ import annotations

import dataclasses
import json
import os
import platform
import sys
import tempfile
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
from replay.schema import OFFBOARD_CYCLE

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


def _measure_loop_timing_without_enforcing() -> None:
    """The benchmark measures the loop at rates a loaded machine should refuse to fly: the
    preflight ``loop_timing`` check still measures and its verdict is printed, but it does not
    stop the benchmark's card."""
    from coaxgcs.session import flight

    check = flight.check_loop_timing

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
        result = fly(sitl.gcs_link, setup)
    timing = next((d for name, _, d in result.checks if name == "loop_timing"), "not run")
    print(f"{rate_hz:5.0f} Hz: preflight loop_timing: {timing}", flush=True)
    cycles = [rec for _, _, rec in read_messages(log, OFFBOARD_CYCLE.topic)]
    run = [c for c in cycles if c["run_time_s"] >= card.settle_s]
    if not run:  # refused before flying (the loop_timing check under this load), or aborted
        print(f"{rate_hz:5.0f} Hz: no cycles flown: {result.outcome}: {result.reason}")
        nan = float("nan")
        return {"rate_hz": rate_hz, "outcome_completed": 0.0, "cycles": 0.0,
                "latency_ms_p50": nan, "latency_ms_p99": nan, "latency_ms_max": nan,
                "solve_ms_p50": nan, "late": nan, "unsent": nan, "holes": nan,
                "missed_share": nan, "reason": result.reason}  # fmt: skip
    lat = np.array([c["latency_s"] for c in run]) * 1e3
    vt = np.array([c["vehicle_time_s"] for c in run])
    holes = int(np.sum(np.maximum(np.round(np.diff(vt) / period) - 1, 0)))
    late_mask = lat > period * 1e3
    unsent_mask = np.array([not c["sent"] for c in run], dtype=bool)
    late, unsent = int(late_mask.sum()), int(unsent_mask.sum())
    instants = len(run) + holes
    missed = int((late_mask | unsent_mask).sum()) + holes  # a late command is also held back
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
        "reason": result.reason,
    }


def main() -> int:
    _measure_loop_timing_without_enforcing()
    print(f"off-board loop benchmark, {time.strftime('%Y-%m-%d %H:%M')} on {platform.machine()} "
          f"({os.cpu_count()} cores), Python {platform.python_version()}")  # fmt: skip
    out: dict[str, float] = {}
    with tempfile.TemporaryDirectory(prefix="coaxgcs-bench-") as tmp:
        for rate in RATES_HZ:
            r = measure(rate, Path(tmp))
            print(
                f"{rate:5.0f} Hz: {r['cycles']:.0f} cycles, latency p50 {r['latency_ms_p50']:.2f} "
                f"ms, p99 {r['latency_ms_p99']:.2f} ms, max {r['latency_ms_max']:.1f} ms, solve "
                f"p50 {r['solve_ms_p50']:.2f} ms; missed {r['missed_share'] * 100:.2f} % "
                f"(late {r['late']:.0f}, unsent {r['unsent']:.0f}, holes {r['holes']:.0f}); "
                f"card {'completed' if r['outcome_completed'] else 'ABORTED: ' + r['reason']}",
                flush=True,
            )
            tag = f"{rate:.0f}hz"
            out[f"latency_ms_p50_{tag}"] = round(r["latency_ms_p50"], 3)
            out[f"latency_ms_p99_{tag}"] = round(r["latency_ms_p99"], 3)
            out[f"missed_cycles_{tag}"] = round(r["missed_share"], 5)
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
