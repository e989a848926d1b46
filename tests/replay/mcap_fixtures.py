"""MCAP flight logs written through the project's own recorder, for the replay tests."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from coaxgcs.recorder import Recorder
from coaxgcs.session.topics import OFFBOARD_CYCLE, REFERENCE
from replay import schema
from tests.replay.helpers import roll_flight

BOOT_UNIX_NS = 1_765_000_000 * 10**9
RX_DELAY_S = 0.004


def write_flight(
    path: Path,
    steps_rad: tuple[float, ...] = (0.1, -0.1, 0.2, 0.0),
    *,
    hold_s: float = 3.0,
    rate_hz: float = 100.0,
    params: dict[str, float] | None = None,
    gap: tuple[float, float] | None = None,
    chunk_size: int = 32 * 1024,
    card_start_s: float = 0.0,
) -> dict[str, np.ndarray]:
    """Record a synthetic roll-step flight; returns the signals written (vehicle time base).

    Attitude, rates and servo outputs at ``rate_hz``, the reference and the off-board cycle at
    half that, step markers on /events, a parameter snapshot as metadata. ``gap`` drops the
    vehicle's messages in that interval of vehicle time (a link gap). The card's timeline
    (``run_time_s`` of the reference and cycle records) starts ``card_start_s`` after the first
    attitude sample; the session records neither before it.
    """
    t, ref, roll, rate = roll_flight(steps_rad, hold_s, rate_hz)
    vt = t + 50.0  # seconds since the vehicle booted
    pwm = np.clip(1540 + 4000 * (ref - roll), 1000, 2000)
    rng = np.random.default_rng(1)
    rx_ns = BOOT_UNIX_NS + ((vt + RX_DELAY_S + 0.001 * rng.random(t.size)) * 1e9).astype(np.int64)
    keep = np.ones(t.size, bool)
    if gap is not None:
        keep &= ~((t >= gap[0]) & (t < gap[1]))
    with Recorder(path, chunk_size=chunk_size) as rec:
        rec.register_topic(REFERENCE)
        rec.register_topic(OFFBOARD_CYCLE)
        rec.add_metadata(schema.META_RECORDING, {"software_version": "test", "sitl": "true"})
        rec.add_metadata(schema.META_PARAMS, {k: repr(v) for k, v in (params or {}).items()})
        for k in range(t.size):
            ns = int(rx_ns[k])
            if keep[k]:
                rec.write(
                    schema.ATTITUDE.topic,
                    ns,
                    {
                        "vehicle_time_s": vt[k],
                        "roll_rad": roll[k],
                        "pitch_rad": 0.0,
                        "yaw_rad": 0.0,
                    },
                )
                rec.write(
                    schema.RATES.topic,
                    ns,
                    {"vehicle_time_s": vt[k], "p_rad_s": rate[k], "q_rad_s": 0.0, "r_rad_s": 0.0},
                )
                servo = {"vehicle_time_s": vt[k], "port": 0}
                servo.update({f"servo{i}_us": 0.0 for i in range(1, 17)})
                servo.update(servo1_us=pwm[k], servo2_us=1540.0, servo3_us=1540.0)
                rec.write(schema.SERVO_OUTPUT.topic, ns, servo)
            if k % 2 == 0 and t[k] >= card_start_s:
                rec.write(
                    REFERENCE.topic,
                    ns,
                    {
                        "vehicle_time_s": vt[k],
                        "run_time_s": t[k] - card_start_s,
                        "roll_rad": ref[k],
                        "pitch_rad": 0.0,
                        "yaw_rad": 0.0,
                    },
                )
                cycle = {
                    "vehicle_time_s": vt[k],
                    "run_time_s": t[k] - card_start_s,
                    "sent": 1,
                    "reason": "",
                    "latency_s": 0.001,
                    "solve_time_s": 0.0005,
                    "status": "solved",
                    "ok": 1,
                    "reference_roll_rad": ref[k],
                    "expected_p_rad_s": rate[k],
                    "expected_q_rad_s": 0.0,
                    "expected_r_rad_s": 0.0,
                    "expected_pwm_roll_us": pwm[k],
                    "expected_pwm_pitch_us": 1540.0,
                    "expected_pwm_yaw_us": float("nan"),  # recorded as null
                }
                rec.write(OFFBOARD_CYCLE.topic, ns, cycle)
        for j, r in enumerate(steps_rad):
            t0 = 1.0 + j * hold_s
            for kind, at in (("step_start", t0), ("step_end", t0 + hold_s - 0.05)):
                rec.write(
                    schema.EVENTS.topic,
                    BOOT_UNIX_NS + int((at + 50.0 + RX_DELAY_S) * 1e9),
                    {
                        "kind": kind,
                        "text": f"{kind} roll {r:+.2f} rad",
                        "severity": 6,
                        "axis": "roll",
                        "to_rad": r,
                    },
                )
    return {"t": t, "ref": ref, "roll": roll, "rate": rate, "pwm": pwm, "keep": keep}
