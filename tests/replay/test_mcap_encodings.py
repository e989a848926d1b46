"""A log written with the high-rate topics as Protobuf (the default) and the same flight written
all in JSON (as every log before it) load into the same FlightLog and the same metrics."""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np
import pytest

from coaxgcs.recorder import Recorder
from replay import load
from replay.mcap_reader import read_mcap
from replay.metrics import analyze
from tests.replay import mcap_fixtures


def _channel_encodings(path: Path) -> set[str]:
    from mcap.reader import make_reader

    with path.open("rb") as fh:
        summary = make_reader(fh).get_summary()
    assert summary is not None
    return {c.message_encoding for c in summary.channels.values()}


def test_protobuf_and_json_logs_of_one_flight_load_the_same(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    binary, text = tmp_path / "protobuf.mcap", tmp_path / "json.mcap"
    mcap_fixtures.write_flight(binary)
    monkeypatch.setattr(mcap_fixtures, "Recorder", functools.partial(Recorder, protobuf_topics=()))
    mcap_fixtures.write_flight(text)
    assert _channel_encodings(binary) == {"json", "protobuf"}
    assert _channel_encodings(text) == {"json"}
    a, b = load(binary), load(text)
    for name in (
        "t_s",
        "angle_rad",
        "rate_rad_s",
        "pwm_us",
        "reference_rad",
        "predicted_rate_rad_s",
        "expected_pwm_us",
    ):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert a.markers == b.markers and a.time_axis == b.time_axis
    ma, mb = analyze(a, "roll"), analyze(b, "roll")
    assert len(ma) == 4 and [m.values for m in ma] == [m.values for m in mb]
    # every stream, the deferred (read-in-full) ones included
    assert sorted(a.streams) == sorted(b.streams)
    for name in a.streams:
        sa, sb = a.streams[name], b.streams[name]
        np.testing.assert_array_equal(sa.t_s, sb.t_s, err_msg=name)
        assert set(sa.columns) >= set(sb.columns), name
        for field, col in sb.columns.items():
            np.testing.assert_array_equal(sa.columns[field], col, err_msg=f"{name} {field}")
    # and the whole content, texts included
    ca, cb = read_mcap(binary), read_mcap(text)
    assert ca.message_counts == cb.message_counts
    for topic, ta in ca.topics.items():
        tb = cb.topics[topic]
        assert set(tb.columns) <= set(ta.columns), topic
        for field, col in tb.columns.items():
            np.testing.assert_array_equal(ta.columns[field], col, err_msg=f"{topic} {field}")
        assert ta.records == tb.records, topic
