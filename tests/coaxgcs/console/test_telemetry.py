"""The console's telemetry store reads typed samples (coaxgcs.wire.samples), decoded once."""

from __future__ import annotations

import math

from coaxgcs.console.telemetry import TelemetryStore
from coaxgcs.contract.modes import MODE_OFFBOARD
from coaxgcs.wire.codec import mavlink


def _feed(store: TelemetryStore, *msgs: object) -> None:
    for m in msgs:
        store.on_message(m, 0)


def test_messages_become_the_vehicle_view_and_plot_rows() -> None:
    store = TelemetryStore(window_s=10.0)
    half = math.sqrt(0.5)
    _feed(
        store,
        mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_GENERIC, mavlink.MAV_AUTOPILOT_GENERIC,
            mavlink.MAV_MODE_FLAG_SAFETY_ARMED | mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
            MODE_OFFBOARD, mavlink.MAV_STATE_ACTIVE, 3,
        ),
        mavlink.MAVLink_attitude_message(2500, 0.1, -0.2, 0.3, 0.5, 0.0, -0.5),
        mavlink.MAVLink_servo_output_raw_message(2_510_000, 0, 1500, 1600, 1400, *[0] * 5),
        # A quarter turn about x: roll 90 deg.
        mavlink.MAVLink_attitude_target_message(2520, 0, [half, half, 0.0, 0.0], 0.1, 0, 0, 0.5),
    )  # fmt: skip
    v = store.vehicle
    assert v.armed and v.custom_mode == MODE_OFFBOARD and v.mode == "OFFBOARD"
    assert v.vehicle_time_s == 2.5
    assert v.attitude_deg is not None and math.isclose(v.attitude_deg[0], math.degrees(0.1))
    assert v.rates_deg_s is not None and math.isclose(v.rates_deg_s[2], math.degrees(-0.5))
    assert v.pwm_us == (1500, 1600, 1400)
    assert v.target_deg is not None and math.isclose(v.target_deg[0], 90.0, abs_tol=1e-9)
    assert v.target_rates_deg_s is not None and math.isclose(v.target_rates_deg_s[0], 5.7295779513)
    w = store.window()
    assert w.roll.tolist() == [[2.5, math.degrees(0.1)]]
    assert w.rate.tolist() == [[2.5, math.degrees(0.5)]]
    assert w.pwm.tolist() == [[2.51, 1500, 1600, 1400]]
    assert w.reference[0, 0] == 2.52 and math.isclose(w.reference[0, 1], 90.0)
    assert v.messages == 4


def test_a_target_that_names_no_attitude_is_skipped_but_counted() -> None:
    store = TelemetryStore()
    _feed(store, mavlink.MAVLink_attitude_target_message(100, 0, [0.0, 0.0, 0.0, 0.0], 0, 0, 0, 0))
    assert store.vehicle.target_deg is None
    assert len(store.window().reference) == 0
    _feed(store, mavlink.MAVLink_attitude_message(200, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    assert store.vehicle.messages == 2


def test_ring_since_keeps_the_rows_from_t0_on_in_order_wrapped_or_not() -> None:
    """since() bisects instead of copying the whole ring: the same rows as the plain filter
    over the rows in order, for every start time, before and after the ring wraps."""
    import numpy as np

    from coaxgcs.console.telemetry import Ring

    for count in (0, 1, 5, 7, 8, 13, 30):  # capacity 8: not full, full, wrapped (twice)
        ring = Ring(capacity=8, width=2)
        rows = [(0.5 * i, float(i), -float(i)) for i in range(count)]
        for r in rows:
            ring.append(*r)
        kept = np.array(rows[-8:]).reshape(-1, 3)
        for t0 in (-1.0, 0.0, 0.25, 0.5, 2.0, 3.1, 6.0, 11.5, 14.5, 99.0):
            want = kept[kept[:, 0] >= t0]
            got = ring.since(t0)
            assert got.shape == want.shape and np.array_equal(got, want), (count, t0)
            if len(got):
                got[0, 1] = 1e9  # a copy: the ring is untouched
                assert np.array_equal(ring.since(t0), want)
        assert ring.since(-1.0).shape == (min(count, 8), 3)
