"""The analysis decodes only the fields it uses; every stream is still there, in full, on use."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from replay import load, schema
from replay.mcap_log import analysis_fields, flightlog_from_content
from replay.mcap_reader import read_mcap
from replay.mcap_streams import McapStreams
from tests.replay.mcap_fixtures import write_flight

CYCLE = "/offboard/cycle"
SERVO = schema.SERVO_OUTPUT.topic
COLUMNS = (
    "angle_rad",
    "rate_rad_s",
    "reference_rad",
    "target_rad",
    "target_rate_rad_s",
    "predicted_rate_rad_s",
    "pwm_us",
    "expected_pwm_us",
)


@pytest.fixture(scope="module")
def flight(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("fields") / "flight.mcap"
    write_flight(path)
    return path


def test_only_the_analysis_fields_are_parsed(flight: Path) -> None:
    content = read_mcap(flight, fields=analysis_fields((1, 2, 3)))
    cycle = content.topics[CYCLE]
    assert not cycle.complete and cycle.numeric
    assert "expected_p_rad_s" in cycle.columns and "expected_pwm_roll_us" in cycle.columns
    assert "solve_time_s" not in cycle.columns  # one of the cycle fields Figure 9 ignores
    servo = content.topics[SERVO]
    assert set(servo.columns) == {"vehicle_time_s", "servo1_us", "servo2_us", "servo3_us"}
    # A topic whose schema holds only what the analysis uses is decoded whole.
    assert content.topics[schema.ATTITUDE.topic].complete
    assert content.topics[schema.EVENTS.topic].complete


def test_columns_and_streams_equal_a_full_decode(flight: Path) -> None:
    full = flightlog_from_content(read_mcap(flight, skip_topics=[schema.MAVLINK_RAW.topic]), flight)
    log = load(flight)
    for name in COLUMNS:
        np.testing.assert_array_equal(getattr(log, name), getattr(full, name), err_msg=name)
    np.testing.assert_array_equal(log.t_s, full.t_s)
    assert log.markers == full.markers and log.aborts == full.aborts
    assert log.warnings == full.warnings
    assert isinstance(log.streams, McapStreams)
    assert log.streams.loaded is None  # nothing read again yet
    assert list(log.streams) == list(full.streams)
    for name, stream in full.streams.items():
        got = log.streams[name]
        np.testing.assert_array_equal(got.t_s, stream.t_s, err_msg=name)
        assert set(got.columns) == set(stream.columns), name
        for field, values in stream.columns.items():
            np.testing.assert_array_equal(got.columns[field], values, err_msg=f"{name}.{field}")
    assert "solve_time_s" in log.streams[CYCLE].columns
    assert "servo16_us" in log.streams[SERVO].columns


def test_other_pwm_channels_are_decoded_when_asked(flight: Path) -> None:
    log = load(flight, pwm_channels=(2, 3, 4))
    full = flightlog_from_content(read_mcap(flight), flight, pwm_channels=(2, 3, 4))
    np.testing.assert_array_equal(log.pwm_us, full.pwm_us)
    assert np.isfinite(log.pwm_us).any()
