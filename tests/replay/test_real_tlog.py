"""A real ``.tlog`` (issue 13 item 7): a pilot-flown ArduCopter's telemetry as a ground
station logged it, with damaged frames and a reboot of the vehicle mid-log.

The log is ``examples/flight_replay/flight.tlog`` of dronekit/dronekit-python (Apache-2.0),
its first 700 s kept (``tests/data/README.md``). Expected counts and values come from
pymavlink's own sequential reader (``mavlogfile``), not from the indexed one replay uses.
"""

from __future__ import annotations

import collections
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from replay import FlightLog, load
from replay.mavlink import mavutil
from replay.steps import find_steps, no_steps_reason

TLOG = Path(__file__).resolve().parents[1] / "data" / "dronekit-python_flight.tlog"


@pytest.fixture(scope="module")
def reference() -> dict[str, Any]:
    mlog = mavutil.mavlogfile(str(TLOG), robust_parsing=True)
    counts: collections.Counter[str] = collections.Counter()
    att: list[tuple[float, float, float]] = []
    while (m := mlog.recv_msg()) is not None:
        counts[m.get_type()] += 1
        if m.get_type() == "ATTITUDE":
            att.append((m.time_boot_ms / 1000.0, m._timestamp, m.roll))
    mlog.close()
    return {"counts": counts, "att": np.array(att)}


@pytest.fixture(scope="module")
def log() -> FlightLog:
    return load(TLOG)


def test_the_kept_log_is_real_and_damaged(reference: dict[str, Any]) -> None:
    assert TLOG.stat().st_size < 2_000_000
    assert reference["counts"]["BAD_DATA"] > 500  # the original's damaged frames, kept
    assert reference["counts"]["ATTITUDE_TARGET"] == 0  # ArduCopter of 2015 sent none


def test_every_attitude_and_servo_message_is_read(
    log: FlightLog, reference: dict[str, Any]
) -> None:
    counts = reference["counts"]
    assert len(log) == counts["ATTITUDE"] == 1863
    assert log.streams["SERVO_OUTPUT_RAW"].t_s.size == counts["SERVO_OUTPUT_RAW"]
    # In the order logged: the joined time axis keeps the two boot sessions apart.
    np.testing.assert_array_equal(log.angle_rad[:, 0], reference["att"][:, 2].astype(np.float32))
    assert np.isfinite(log.rate_rad_s[:, 0]).all()
    # Servo outputs come at about 3 Hz (every 0.34 s), not in step with ATTITUDE: each is held
    # until the next is due (2.5 intervals, 0.86 s), so an attitude sample is empty only where
    # the latest servo output is older (the first seconds, at 1 Hz, a few late frames).
    st = np.sort(log.streams["SERVO_OUTPUT_RAW"].t_s)
    assert np.median(np.diff(st)) == pytest.approx(0.34, abs=0.02)
    latest = st[np.maximum(np.searchsorted(st, log.t_s, side="right") - 1, 0)]
    held = (latest <= log.t_s) & (log.t_s - latest <= 2.5 * np.median(np.diff(st)))
    np.testing.assert_array_equal(np.isfinite(log.pwm_us[:, 0]), held)
    assert int(np.sum(~held)) <= 10  # 54 with a fixed 0.5 s hold


def test_the_reboot_is_joined_on_the_receive_clock(
    log: FlightLog, reference: dict[str, Any]
) -> None:
    boot, receive = reference["att"][:, 0], reference["att"][:, 1]
    assert int(np.sum(np.diff(boot) < -1.0)) == 1  # time_boot_ms restarts once
    reboots = [w for w in log.warnings if "rebooted" in w]
    assert len(reboots) == 1 and "from 279.4 s to 19.0 s" in reboots[0], log.warnings
    assert bool(np.all(np.diff(log.t_s) > 0))
    # The axis spans what the ground saw (not the second session's boot clock alone), to
    # within the vehicle clock's drift against the ground's (1.4 s in 700 s here).
    assert log.duration_s == pytest.approx(receive[-1] - receive[0], rel=0.003)
    # Within a session, the vehicle's own clock.
    np.testing.assert_allclose(np.diff(log.t_s[:600]), np.diff(boot[:600]), atol=1e-9)
    (gap,) = [g for g in log.gaps if g.duration_s > 5.0]
    assert gap.duration_s == pytest.approx(18.8, abs=0.1)  # the ground waited for the reboot


def test_zero_steps_and_why(log: FlightLog) -> None:
    assert find_steps(log, "roll") == []
    assert no_steps_reason(log, "roll") == (
        "no roll reference or attitude target in this log, and no step markers"
    )
