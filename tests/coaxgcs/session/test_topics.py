"""The session's log records against the one schema the replay loader reads them by.

A real MCAP file is written through the recorder with the link's ATTITUDE records (from real
pymavlink messages), the session's reference and off-board cycle records and its step marks,
and read back with :func:`replay.mcap_log.load_mcap`: every column the loader fills from the
session's topics must come out as written.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from coaxgcs.recorder.topics import telemetry_records
from coaxgcs.recorder.writer import Recorder
from coaxgcs.session.events import Mark
from coaxgcs.session.offboard import CycleRecord
from coaxgcs.session.run_log import mark_record
from coaxgcs.session.topics import OFFBOARD_CYCLE, REFERENCE, SESSION_TOPICS
from coaxgcs.wire.codec import mavlink
from replay import mcap_log, schema
from replay.mcap_log import load_mcap


def _cycle(t: float, k: int) -> CycleRecord:
    v = np.array([0.1, 0.2, 0.3]) * k
    return CycleRecord(
        vehicle_time_s=t, run_time_s=t - 1.0, received_s=t, sent=True, reason="",
        latency_s=0.001, solve_time_s=0.0005, status="solved", ok=True,
        reference_rad=np.array([0.05, 0.0, 0.0]), u_Nm=v, controls=v / 4,
        expected_pwm_us=np.array([1500.0, 1510.0, 1520.0]) + k, d_hat_rad_s2=v,
        x_s=np.zeros(6), u_s_Nm=v, y_s_rad=v, expected_rate_rad_s=np.array([0.4, 0.5, 0.6]),
    )  # fmt: skip


def test_cycle_records_have_exactly_the_schemas_fields_the_loader_reads_by_name() -> None:
    assert tuple(_cycle(1.0, 1).to_record()) == OFFBOARD_CYCLE.fields
    fields = set(OFFBOARD_CYCLE.fields)
    for name in (
        *mcap_log.REFERENCE_FIELDS,
        *mcap_log.EXPECTED_RATE_FIELDS,
        *mcap_log.EXPECTED_PWM_FIELDS,
    ):
        assert name in fields
    assert mcap_log.REFERENCE_TOPIC == REFERENCE.topic == "/session/reference"
    assert OFFBOARD_CYCLE.topic == "/offboard/cycle"
    assert set(schema.REFERENCE_ANGLE_FIELDS) <= set(REFERENCE.fields)
    assert SESSION_TOPICS == (REFERENCE, OFFBOARD_CYCLE)


def test_a_session_log_reads_back_with_reference_expectations_and_step_markers(
    tmp_path: Path,
) -> None:
    path = tmp_path / "session.mcap"
    rec = Recorder(path)
    for spec in (*schema.TOPICS.values(), *SESSION_TOPICS):
        rec.register_topic(spec)
    t0_ns = 1_700_000_000_000_000_000
    step = math.radians(5.0)
    for k in range(200):  # 2 s at 100 Hz on the vehicle's clock from 10 s
        t = 10.0 + k * 0.01
        ns = t0_ns + int(k * 0.01 * 1e9)
        msg = mavlink.MAVLink_attitude_message(int(t * 1000), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        for topic, record in telemetry_records(msg):
            rec.write(topic, ns, record)
        ref = step if t >= 11.0 else 0.0
        angles = dict(zip(schema.REFERENCE_ANGLE_FIELDS, (ref, 0.0, 0.0), strict=True))
        rec.write(REFERENCE.topic, ns, {"vehicle_time_s": t, "run_time_s": t - 10.0, **angles})
        rec.write(OFFBOARD_CYCLE.topic, ns, _cycle(t, k).to_record())
    for kind, t in (("start", 11.0), ("end", 11.9)):
        mark = Mark(0.0, f"step_{kind}", f"{kind} roll[0] step",
                    {"axis": "roll", "from_rad": 0.0, "to_rad": step})  # fmt: skip
        ns = t0_ns + int((t - 10.0) * 1e9)
        rec.write(schema.EVENTS.topic, ns, mark_record(mark, t))
    rec.close()

    log = load_mcap(path)
    assert log.reference_rad[0, 0] == 0.0
    assert log.reference_rad[-1, 0] == pytest.approx(step)
    assert np.nanmax(log.predicted_rate_rad_s, axis=0) == pytest.approx([0.4, 0.5, 0.6])
    assert log.expected_pwm_us[-1] == pytest.approx([1500.0 + 199, 1510.0 + 199, 1520.0 + 199])
    starts = [m for m in log.markers if m.kind == "start"]
    ends = [m for m in log.markers if m.kind == "end"]
    assert len(starts) == 1 and len(ends) == 1
    assert starts[0].axis == "roll" and starts[0].target_rad == pytest.approx(step)
    assert starts[0].t_s == pytest.approx(1.0, abs=0.02)  # on the log's time base (from 10 s)
