"""MCAP logs written by the real recorder load into the FlightLog columns, fast and exactly."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.records import Channel, Message
from mcap.stream_reader import StreamReader

from replay import load, schema
from replay.errors import LogReadError
from replay.mcap_reader import read_mcap
from replay.metrics import analyze
from tests.replay.mcap_fixtures import write_flight


@pytest.fixture(scope="module")
def flight(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, np.ndarray]]:
    path = tmp_path_factory.mktemp("mcap") / "flight.mcap"
    written = write_flight(path, params={"MPC_N": 4.0, "ESO_P1": -40.0})
    return path, written


def test_columns_are_what_was_recorded(flight: tuple[Path, dict[str, np.ndarray]]) -> None:
    path, w = flight
    log = load(path)
    assert log.source == "mcap"
    assert len(log) == w["t"].size
    np.testing.assert_allclose(log.t_s, w["t"] - w["t"][0], atol=1e-9)
    np.testing.assert_array_equal(log.angle_rad[:, 0], w["roll"])
    np.testing.assert_array_equal(log.rate_rad_s[:, 0], w["rate"])
    np.testing.assert_array_equal(log.pwm_us[:, 0], w["pwm"])
    # The reference and the off-board cycle come at half rate: held onto the attitude samples.
    np.testing.assert_array_equal(log.reference_rad[::2, 0], w["ref"][::2])
    np.testing.assert_array_equal(log.reference_rad[1::2, 0], w["ref"][::2][: w["ref"][1::2].size])
    np.testing.assert_array_equal(log.predicted_rate_rad_s[::2, 0], w["rate"][::2])
    np.testing.assert_array_equal(log.expected_pwm_us[::2, 0], w["pwm"][::2])
    assert np.isnan(log.expected_pwm_us[:, 2]).all()  # recorded as null
    assert np.isnan(log.target_rad).all()  # no ATTITUDE_TARGET in this log
    assert log.gaps == () and log.dropped_samples == 0
    assert log.rate_hz == pytest.approx(100.0)
    assert log.metadata[schema.META_PARAMS] == {"MPC_N": "4.0", "ESO_P1": "-40.0"}
    assert "/offboard/cycle" in log.streams and "/vehicle/servo_output" in log.streams


def test_markers_and_steps(flight: tuple[Path, dict[str, np.ndarray]]) -> None:
    log = load(flight[0])
    starts = [m for m in log.markers if m.kind == "start"]
    # Events carry no vehicle time: they are put on it through the clock fit (within 2 ms).
    np.testing.assert_allclose([m.t_s for m in starts], [1.0, 4.0, 7.0, 10.0], atol=2e-3)
    assert [m.target_rad for m in starts] == [0.1, -0.1, 0.2, 0.0]
    ms = analyze(log, "roll")
    assert [round(m.step.size_rad, 6) for m in ms] == [0.1, -0.2, 0.3, -0.2]
    assert all(m.step.marked for m in ms)
    analytic = 100 * math.exp(-math.pi * 0.5 / math.sqrt(1 - 0.25))
    for m in ms:
        assert m.reason is None
        assert m.values["overshoot_pct"] == pytest.approx(analytic, abs=0.5)


def _reference_decode(path: Path) -> dict[str, dict[str, np.ndarray]]:
    """Every topic decoded message by message with mcap's reader: json.loads for the JSON
    channels, mcap-protobuf-support's decoder (the schema in the file, nothing of coaxgcs)
    for the Protobuf ones."""
    from mcap_protobuf.decoder import DecoderFactory

    protobuf = DecoderFactory()
    rows: dict[str, list[dict[str, object]]] = {}
    with path.open("rb") as f:
        for sch, channel, message in make_reader(f).iter_messages(log_time_order=False):
            if channel.message_encoding == "protobuf":
                decode = protobuf.decoder_for(channel.message_encoding, sch)
                assert decode is not None, channel.topic
                obj = {fd.name: v for fd, v in decode(message.data).ListFields()}
            else:
                obj = json.loads(message.data)
            rows.setdefault(channel.topic, []).append(obj)
    out: dict[str, dict[str, np.ndarray]] = {}
    for topic, objs in rows.items():
        keys = [k for k, v in objs[0].items() if not isinstance(v, str)]
        out[topic] = {
            k: np.array([np.nan if o.get(k) is None else o[k] for o in objs], float) for k in keys
        }
    return out


def test_fast_decoding_equals_a_message_by_message_reader(
    flight: tuple[Path, dict[str, np.ndarray]],
) -> None:
    path = flight[0]
    fast = read_mcap(path, text_topics=[schema.EVENTS.topic])
    ref = _reference_decode(path)
    assert {k for k, v in fast.topics.items() if len(v)} == set(ref)
    for topic, cols in ref.items():
        for k, v in cols.items():
            np.testing.assert_array_equal(fast.topics[topic].columns[k], v, err_msg=f"{topic} {k}")
    kinds = [r["kind"] for r in fast.topics[schema.EVENTS.topic].records]
    assert kinds.count("step_start") == 4 and kinds.count("step_end") == 4


def test_truncated_log_reads_up_to_last_record(
    flight: tuple[Path, dict[str, np.ndarray]], tmp_path: Path
) -> None:
    path, w = flight
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    log = load(cut)
    assert any("truncated" in m for m in log.warnings)
    n = len(log)
    # mcap's own StreamReader, record by record, is the reference for what the cut file holds.
    assert n == _complete_attitude_messages(cut) and 0.3 * w["t"].size < n < w["t"].size
    np.testing.assert_array_equal(log.angle_rad[:, 0], w["roll"][:n])
    ms = analyze(log, "roll")
    assert len(ms) >= 2 and ms[0].reason is None


def _complete_attitude_messages(path: Path) -> int:
    """Attitude messages mcap's own StreamReader recovers from a cut file, record by record."""
    channels: dict[int, str] = {}
    count = 0
    with path.open("rb") as f:
        try:
            for record in StreamReader(f).records:
                if isinstance(record, Channel):
                    channels[record.id] = record.topic
                elif isinstance(record, Message):
                    count += channels.get(record.channel_id) == schema.ATTITUDE.topic
        except Exception:  # the reader fails at the cut; everything before it counts
            pass
    return count


def test_every_cut_point_reads_what_the_file_holds(
    flight: tuple[Path, dict[str, np.ndarray]], tmp_path: Path
) -> None:
    path, w = flight
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    # Cuts anywhere: inside a chunk, inside its message indexes, in the summary.
    for share in np.linspace(0.05, 0.999, 23):
        cut.write_bytes(data[: int(len(data) * share)])
        log = load(cut)
        n = len(log)
        assert n == _complete_attitude_messages(cut), share
        np.testing.assert_array_equal(log.angle_rad[:, 0], w["roll"][:n])


def test_link_gap_is_visible_and_named(tmp_path: Path) -> None:
    path = tmp_path / "gap.mcap"
    write_flight(path, gap=(4.5, 5.0))
    log = load(path)
    assert len(log.gaps) == 1
    g = log.gaps[0]
    assert g.start_s == pytest.approx(4.49, abs=1e-6) and g.end_s == pytest.approx(5.0, abs=1e-6)
    assert g.missing_samples == 50 and log.dropped_samples == 50
    ms = analyze(log, "roll")
    gap_step = next(m for m in ms if m.step.start_s == pytest.approx(4.0, abs=0.011))
    assert gap_step.values["rise_time_s"] is None
    assert "link gap of 0.51 s" in (gap_step.reason or "")
    assert ms[0].reason is None  # the step before the gap is untouched


def test_not_mcap_is_refused_with_the_file_named(tmp_path: Path) -> None:
    bad = tmp_path / "junk.mcap"
    bad.write_bytes(b"not an mcap file at all")
    with pytest.raises(LogReadError, match=re.escape("junk.mcap: not an MCAP file")):
        load(bad)
    other = tmp_path / "notes.txt"
    other.write_text("x")
    with pytest.raises(LogReadError, match=re.escape("unknown log type '.txt'")):
        load(other)
    with pytest.raises(LogReadError, match=re.escape("missing.mcap: no such file")):
        load(tmp_path / "missing.mcap")
