"""The high-rate topics as Protobuf: the bytes are the descriptor's message, independent readers
decode every channel, and the column reader's fast path agrees with the general parser."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from mcap.reader import make_reader
from mcap.writer import Writer
from mcap_protobuf.decoder import DecoderFactory

from coaxgcs.recorder import Recorder
from coaxgcs.recorder.protobuf import PROTOBUF_TOPICS, ProtobufEncoder, descriptor_set
from coaxgcs.recorder.repair import read_messages
from replay.mcap_log import analysis_fields
from replay.mcap_reader import read_mcap
from replay.schema import (
    ATTITUDE,
    ATTITUDE_TARGET,
    EVENTS,
    OFFBOARD_CYCLE,
    SERVO_OUTPUT,
    SESSION_TOPICS,
    TOPICS,
    TopicSpec,
)

SPECS = {**TOPICS, **{s.topic: s for s in SESSION_TOPICS}}


def _message_class(spec: TopicSpec) -> Any:
    """The message class from the descriptor alone (google.protobuf, nothing of coaxgcs)."""
    fds = descriptor_pb2.FileDescriptorSet.FromString(descriptor_set(spec))
    pool = descriptor_pool.DescriptorPool()
    for f in fds.file:
        pool.Add(f)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(spec.schema_name))


def _record(spec: TopicSpec, k: int) -> dict[str, Any]:
    """A record of every field: 0 and negative values, a null, and text."""
    out: dict[str, Any] = {}
    for j, (name, prop) in enumerate(spec.schema["properties"].items()):
        kind = prop["type"] if isinstance(prop["type"], str) else prop["type"][0]
        if kind == "integer":
            out[name] = (k + j) % 3 - 1
        elif kind == "string":
            out[name] = f"{name} {k} é"
        elif isinstance(prop["type"], list) and (k + j) % 4 == 0:
            out[name] = None
        else:
            out[name] = 0.0 if j == 1 else (k + 1) * 0.1 * (j + 1) * (-1) ** j
    return out


@pytest.mark.parametrize("topic", sorted(PROTOBUF_TOPICS))
def test_the_encoders_bytes_are_the_descriptors_message(topic: str) -> None:
    spec = SPECS[topic]
    cls = _message_class(spec)
    for k in range(4):
        rec = _record(spec, k)
        msg = cls.FromString(ProtobufEncoder(spec)(rec))
        for name, value in rec.items():
            assert msg.HasField(name), name  # explicit presence: 0 and "" are written too
            got = getattr(msg, name)
            if value is None:
                assert math.isnan(got), name
            else:
                assert got == value, name
        # The same message as google.protobuf's own serializer makes (field order aside).
        fields = {n: (math.nan if v is None else v) for n, v in rec.items()}
        assert cls.FromString(cls(**fields).SerializeToString()).ListFields().__len__() == len(rec)


def test_every_channel_of_a_recording_decodes_in_an_independent_reader(tmp_path: Path) -> None:
    """mcap's reader with mcap-protobuf-support (what Foxglove-style tools do: the schema in
    the file), JSON channels with json: every message of every channel decodes."""
    path = tmp_path / "all.mcap"
    with Recorder(path) as rec:
        for spec in SESSION_TOPICS:
            rec.register_topic(spec)
        for k in range(300):
            for topic in PROTOBUF_TOPICS:
                assert rec.write(topic, 1_000 + k, _record(SPECS[topic], k))
            rec.write(EVENTS.topic, 1_000 + k, {"kind": "note", "text": "x", "severity": 6})
        stats = rec.close()
    assert stats.dropped == 0
    decoded: dict[str, list[Any]] = {}
    with path.open("rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None
        for channel in summary.channels.values():
            schema = summary.schemas[channel.schema_id]
            if channel.topic in PROTOBUF_TOPICS:
                assert (channel.message_encoding, schema.encoding) == ("protobuf", "protobuf")
        for _, channel, _, obj in reader.iter_decoded_messages(
            topics=sorted(PROTOBUF_TOPICS), log_time_order=False
        ):
            decoded.setdefault(channel.topic, []).append(obj)
    assert {t: len(v) for t, v in decoded.items()} == dict.fromkeys(PROTOBUF_TOPICS, 300)
    content = read_mcap(path)
    for topic, objs in decoded.items():
        cols = content.topics[topic].columns
        for name in SPECS[topic].fields:
            if name in cols:  # numbers: the column reader and the independent one agree
                np.testing.assert_array_equal(
                    cols[name], [getattr(o, name) for o in objs], err_msg=f"{topic} {name}"
                )
            else:  # text
                texts = [r[name] for r in content.topics[topic].records]
                assert texts == [getattr(o, name) for o in objs]
    # read_messages gives the JSON records' dicts back: null as None, integers as ints
    back = [d for _, _, d in read_messages(path, ATTITUDE_TARGET.topic)]
    assert back[0] == _record(ATTITUDE_TARGET, 0)
    assert isinstance(back[0]["type_mask"], int)


def _write_raw(path: Path, spec: TopicSpec, messages: list[bytes]) -> None:
    """A file whose channel holds these bytes as they are (not the recorder's layout)."""
    with path.open("wb") as fh:
        w = Writer(fh)
        w.start()
        sid = w.register_schema(spec.schema_name, "protobuf", descriptor_set(spec))
        cid = w.register_channel(spec.topic, "protobuf", sid)
        for k, data in enumerate(messages):
            w.add_message(cid, k, data, k)
        w.finish()


def test_records_off_the_fixed_layout_are_read_by_the_general_parser(tmp_path: Path) -> None:
    """google.protobuf's own bytes (fields in number order: the strings among the numbers),
    a field left out, and the recorder's layout, in one channel: every value where it was."""
    spec = OFFBOARD_CYCLE
    cls = _message_class(spec)
    encode = ProtobufEncoder(spec)
    recs = [_record(spec, k) for k in range(40)]
    data: list[bytes] = []
    for k, rec in enumerate(recs):
        if k % 3 == 0:
            data.append(cls(**{n: (math.nan if v is None else v) for n, v in rec.items()})
                        .SerializeToString())  # fmt: skip
        elif k % 3 == 1:
            del rec["latency_s"]  # absent: NaN in the column
            data.append(encode(rec))
        else:
            data.append(encode(rec))
    path = tmp_path / "mixed.mcap"
    _write_raw(path, spec, data)
    topic = read_mcap(path).topics[spec.topic]
    for name in ("vehicle_time_s", "latency_s", "sent", "x_s_p_rad_s", "expected_r_rad_s"):
        want = [math.nan if r.get(name) is None else r[name] for r in recs]
        np.testing.assert_array_equal(topic.columns[name], want, err_msg=name)
    assert [r["status"] for r in topic.records] == [r["status"] for r in recs]
    # and with only the analysis' fields asked for
    part = read_mcap(path, fields=analysis_fields()).topics[spec.topic]
    assert not part.complete and "latency_s" not in part.columns
    np.testing.assert_array_equal(part.columns["vehicle_time_s"], topic.columns["vehicle_time_s"])


def test_a_foreign_protobuf_message_with_varints_is_read(tmp_path: Path) -> None:
    """A message of another writer (int32 and implicit-presence fields, no fixed layout)."""
    fds = descriptor_pb2.FileDescriptorSet()
    f = fds.file.add(name="other/x.proto", package="other", syntax="proto3")
    m = f.message_type.add(name="X")
    FDP = descriptor_pb2.FieldDescriptorProto
    m.field.add(name="count", number=1, type=FDP.TYPE_INT32, label=FDP.LABEL_OPTIONAL)
    m.field.add(name="value", number=2, type=FDP.TYPE_DOUBLE, label=FDP.LABEL_OPTIONAL)
    pool = descriptor_pool.DescriptorPool()
    pool.Add(f)
    cls = message_factory.GetMessageClass(pool.FindMessageTypeByName("other.X"))
    path = tmp_path / "foreign.mcap"
    with path.open("wb") as fh:
        w = Writer(fh)
        w.start()
        sid = w.register_schema("other.X", "protobuf", fds.SerializeToString())
        cid = w.register_channel("/x", "protobuf", sid)
        for k in range(5):  # k = 0: both fields at their default, written as nothing
            w.add_message(cid, k, cls(count=k * 300, value=k * 0.5).SerializeToString(), k)
        w.finish()
    cols = read_mcap(path).topics["/x"].columns
    assert cols["count"].tolist() == [0, 300, 600, 900, 1200]
    assert cols["value"].tolist() == [0.0, 0.5, 1.0, 1.5, 2.0]


def test_a_record_its_message_cannot_hold_is_dropped_and_counted(tmp_path: Path) -> None:
    path = tmp_path / "bad.mcap"
    good = {"vehicle_time_s": 1.0, "roll_rad": 0.1, "pitch_rad": 0.0, "yaw_rad": 0.0}
    servo = {"vehicle_time_s": 1.0, "port": 0, **{f"servo{i}_us": 1500.0 for i in range(1, 17)}}
    with Recorder(path) as rec:
        rec.write(ATTITUDE.topic, 1, good)
        rec.write(ATTITUDE.topic, 2, {**good, "extra_rad": 1.0})  # not in the schema
        rec.write(ATTITUDE.topic, 3, {**good, "roll_rad": "0.1"})  # text for a number
        rec.write(SERVO_OUTPUT.topic, 4, {**servo, "port": 0.5})  # not an integer
        rec.write(SERVO_OUTPUT.topic, 5, {**servo, "port": 1.0})  # an integer, as a float
        stats = rec.close()
    assert stats.dropped == 3
    assert stats.per_topic[ATTITUDE.topic] == 1 and stats.per_topic[SERVO_OUTPUT.topic] == 1
    [(_, _, back)] = list(read_messages(path, SERVO_OUTPUT.topic))
    assert back["port"] == 1


def _cycle(rate_level: bool) -> Any:
    from coaxgcs.session.offboard import CycleRecord

    v3 = np.array([0.1, -0.2, 0.3])
    return CycleRecord(
        vehicle_time_s=12.5, run_time_s=2.5, received_s=100.0, sent=True, reason="",
        latency_s=0.002, solve_time_s=0.001, status="solved", ok=True, reference_rad=v3,
        u_Nm=v3 * 2, controls=v3 / 2, expected_pwm_us=v3 + 1500, d_hat_rad_s2=-v3,
        x_s=np.arange(6.0), u_s_Nm=v3, y_s_rad=v3, expected_rate_rad_s=v3 * 3,
        rate_cmd_rad_s=v3 * 4 if rate_level else None,
        u_s_rad_s=v3 * 5 if rate_level else None,
        plan_rate_rad_s=v3 * 6 if rate_level else None,
    )  # fmt: skip


@pytest.mark.parametrize("rate_level", [False, True])
def test_the_loops_cycle_records_are_written_whole(tmp_path: Path, rate_level: bool) -> None:
    """Both loops' cycle records fit the message (the rate loop's extra fields included) and
    come back as written; the torque loop's lack of them keeps the fixed layout (NaN)."""
    rec = _cycle(rate_level).to_record()
    path = tmp_path / "cycle.mcap"
    with Recorder(path, register_link_topics=False) as recorder:
        recorder.register_topic(OFFBOARD_CYCLE)
        for k in range(3):
            assert recorder.write(OFFBOARD_CYCLE.topic, k, rec)
        stats = recorder.close()
    assert stats.dropped == 0
    back = [d for _, _, d in read_messages(path, OFFBOARD_CYCLE.topic)]
    assert len(back) == 3
    assert {k: v for k, v in back[0].items() if v is not None} == {
        k: v for k, v in rec.items() if not (isinstance(v, float) and math.isnan(v))
    }
    cols = read_mcap(path).topics[OFFBOARD_CYCLE.topic].columns
    np.testing.assert_array_equal(cols["rate_cmd_q_rad_s"], [-0.8 if rate_level else math.nan] * 3)
    # The numbers take the same bytes either way: only the text "rate" (tag 1001: 2 bytes,
    # length 1 byte) tells the rate loop's record apart.
    encode = ProtobufEncoder(OFFBOARD_CYCLE)
    assert len(encode(_cycle(True).to_record())) - len(encode(_cycle(False).to_record())) == 7


def test_odd_values_never_stop_the_recording(tmp_path: Path) -> None:
    """A lone surrogate in a text, an integer too large for a double: the record is kept
    (the text escaped) or dropped and counted; the recording goes on."""
    rec = _cycle(False).to_record()
    path = tmp_path / "odd.mcap"
    with Recorder(path, register_link_topics=False) as recorder:
        recorder.register_topic(OFFBOARD_CYCLE)
        assert recorder.write(OFFBOARD_CYCLE.topic, 1, {**rec, "reason": "bad \udc80 byte"})
        assert recorder.write(OFFBOARD_CYCLE.topic, 2, {**rec, "latency_s": 10**400})
        assert recorder.write(OFFBOARD_CYCLE.topic, 3, rec)
        stats = recorder.close()
    assert stats.dropped == 1 and stats.written == 2
    back = [d for _, _, d in read_messages(path, OFFBOARD_CYCLE.topic)]
    assert [d["reason"] for d in back] == ["bad \\udc80 byte", ""]
