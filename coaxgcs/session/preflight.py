"""The session's preflight: which checks a card gets, in order, and how the ground-only ones
are judged from the vehicle's reports.

The checks that need I/O (:data:`IO_CHECKS`: parameters read back, the loop's timing, gain
upload, disturbance set-up) are performed by the runner (:mod:`coaxgcs.session.checks`); the
others (:func:`judge`) are pure functions of the last link report, heartbeat and ATTITUDE.
"""

from __future__ import annotations

import numpy as np

from coaxgcs.session.card import StepCard
from coaxgcs.session.events import AttitudeSample, LinkReport, VehicleReport

#: Preflight checks that need I/O: the machine asks with RunCheck, the runner answers.
IO_CHECKS = ("parameters_verified", "loop_timing", "gains_uploaded", "disturbance_set")
#: Messages whose achieved rate preflight checks against the card's telemetry rate.
CHECKED_STREAMS = ("ATTITUDE", "SERVO_OUTPUT_RAW")


def preflight_checks(card: StepCard) -> tuple[str, ...]:
    """The checks, in the order they run, for ``card``.

    Every check that can refuse without changing the vehicle runs first (link, rates, the
    vehicle's state, its parameters read back, the loop's timing), the ones that write to it
    (gain upload, disturbance set-up) last: an armed or tilted vehicle is refused before
    anything is uploaded to it.
    """
    checks = ["link_healthy", "message_rates", "vehicle_state", "parameters_verified"]
    if card.mode == "offboard":
        checks.append("loop_timing")  # after the parameters: it needs the off-board timeout
    if card.mode == "onboard":
        checks.append("gains_uploaded")
    if card.disturbance.kind != "none":
        checks.append("disturbance_set")
    return tuple(checks)


def judge(
    name: str,
    now: float,
    card: StepCard,
    *,
    link: LinkReport | None,
    vehicle: VehicleReport | None,
    sample: AttitudeSample | None,
    still_rate_deg_s: float,
) -> tuple[bool, str]:
    """``(passed, detail)`` of the ground-only check ``name`` at ``now``, from the last link
    report, heartbeat and ATTITUDE; ``still_rate_deg_s`` is the largest |rate| of a vehicle
    standing still."""
    if name == "link_healthy":
        if link is None:
            return False, "no link report yet"
        if not link.connected:
            return False, f"link not connected ({link.detail or 'no heartbeat'})"
        if sample is None:
            return False, "no ATTITUDE received"
        age = now - sample.now_s
        if age > card.limits.max_link_silence_s:
            return False, f"last ATTITUDE {age:.2f} s old"
        return True, f"heartbeat fresh, ATTITUDE {age * 1000:.0f} ms old"
    if name == "message_rates":
        if link is None:
            return False, "no link report yet"
        if not link.rates_measured:
            return (
                False,
                f"rates not measured yet since {card.telemetry_rate_hz:g} Hz was asked",
            )
        want = card.min_rate_share * card.telemetry_rate_hz
        got = {m: link.rates_hz.get(m, 0.0) for m in CHECKED_STREAMS}
        short = {m: r for m, r in got.items() if r < want}
        text = ", ".join(f"{m} {r:.1f} Hz" for m, r in got.items())
        if short:
            return False, f"{text}; need {want:.0f} Hz of {card.telemetry_rate_hz:g} Hz asked"
        return True, f"{text} (asked {card.telemetry_rate_hz:g} Hz)"
    if name == "vehicle_state":
        if vehicle is None:
            return False, "no heartbeat decoded yet"
        if vehicle.armed:
            return False, "vehicle already armed"
        if sample is None:
            return False, "no ATTITUDE received"
        tilt = float(np.degrees(np.max(np.abs(sample.angles_rad[:2]))))
        if tilt > card.settle_tolerance_deg:
            return False, f"not level: tilt {tilt:.1f} deg > {card.settle_tolerance_deg:g} deg"
        rate = float(np.degrees(np.max(np.abs(sample.rates_rad_s))))
        if rate > still_rate_deg_s:
            return False, f"not still: |rate| {rate:.1f} deg/s"
        return True, f"disarmed, {vehicle.mode}, level (tilt {tilt:.1f} deg)"
    raise AssertionError(f"unknown check {name}")  # preflight_checks names only these
