"""The MCAP recorder writes real files that the indexed reader accepts; kill -9 loses <= 1 s."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader

from coaxgcs.errors import LogError
from coaxgcs.recorder import Recorder, repair, summarize
from coaxgcs.recorder.protobuf import PROTOBUF_TOPICS
from coaxgcs.recorder.repair import read_messages
from replay.schema import (
    ATTITUDE,
    EVENTS,
    LINK_HEALTH,
    MAVLINK_RAW,
    TOPICS,
    TopicSpec,
    object_schema,
)


def _attitude(i: int) -> dict[str, float]:
    return {"vehicle_time_s": i * 0.004, "roll_rad": 0.001 * i, "pitch_rad": 0.0, "yaw_rad": 0.0}


def test_records_every_message_and_a_valid_summary(tmp_path: Path) -> None:
    path = tmp_path / "a.mcap"
    t0 = time.time_ns()
    with Recorder(path) as rec:
        for i in range(1000):
            assert rec.write(ATTITUDE.topic, t0 + i * 4_000_000, _attitude(i))
        rec.write(EVENTS.topic, t0, {"kind": "note", "text": "hello", "severity": 6})
        rec.write(
            MAVLINK_RAW.topic,
            t0,
            {
                "direction": "rx",
                "msg_id": 0,
                "msg_name": "HEARTBEAT",
                "system_id": 1,
                "component_id": 1,
                "seq": 0,
                "frame_b64": b"\xfd\x09\x00",
            },
        )
        rec.add_metadata("coaxgcs.recording", {"connection": "udpin:127.0.0.1:1", "sitl": True})
    with path.open("rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        counts = {
            summary.channels[c].topic: n
            for c, n in summary.statistics.channel_message_counts.items()
        }
        assert counts[ATTITUDE.topic] == 1000
        assert counts[EVENTS.topic] == 1
        # every link topic has its channel; the high-rate ones a Protobuf descriptor (the
        # message's full name), the others a JSON schema of type object
        assert {c.topic for c in summary.channels.values()} >= set(TOPICS)
        for channel in summary.channels.values():
            schema = summary.schemas[channel.schema_id]
            if channel.topic in PROTOBUF_TOPICS:
                assert (schema.encoding, channel.message_encoding) == ("protobuf", "protobuf")
                assert schema.name == TOPICS[channel.topic].schema_name
            else:
                assert (schema.encoding, channel.message_encoding) == ("jsonschema", "json")
                assert json.loads(schema.data)["type"] == "object"
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        assert meta["coaxgcs.recording"]["sitl"] == "True"
        msgs = list(reader.iter_messages(topics=[MAVLINK_RAW.topic]))
    raw = json.loads(msgs[0][2].data)
    assert raw["frame_b64"] == "/QkA"  # base64 of the bytes given
    last = [d for _, _, d in read_messages(path, ATTITUDE.topic)][-1]
    assert last["roll_rad"] == pytest.approx(0.999)


def test_nan_becomes_null_and_unknown_topic_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "n.mcap"
    with Recorder(path) as rec:
        rec.write(LINK_HEALTH.topic, 1, {"link_up": 0, "latency_s": math.nan})
        with pytest.raises(LogError, match="never registered"):
            rec.write("/nope", 1, {})
    ((_, _, data),) = list(read_messages(path, LINK_HEALTH.topic))
    assert data["latency_s"] is None


def test_other_parts_register_their_own_topics(tmp_path: Path) -> None:
    spec = TopicSpec(
        "/offboard/control",
        "test.Control",
        object_schema("test.Control", {"u_roll_Nm": {"type": "number"}}),
        "test",
    )
    path = tmp_path / "c.mcap"
    with Recorder(path, register_link_topics=False) as rec:
        rec.register_topic(spec)
        rec.register_topic(spec)  # twice is harmless
        with pytest.raises(LogError, match="another schema"):
            rec.register_topic(TopicSpec(spec.topic, "x", object_schema("x", {}), ""))
        rec.write(spec.topic, 5, {"u_roll_Nm": 0.5})
    s = summarize(path)
    assert s.complete and list(s.topics) == ["/offboard/control"]
    assert s.topics["/offboard/control"].count == 1


def test_full_queue_drops_and_counts_never_blocks(tmp_path: Path) -> None:
    with Recorder(tmp_path / "d.mcap", max_queued=0) as rec:
        results = [rec.write(ATTITUDE.topic, i, _attitude(i)) for i in range(500)]
    assert not any(results)
    assert rec.stats().dropped == 500 and rec.stats().written == 0


def test_summarize_counts_rates_and_duration(tmp_path: Path) -> None:
    path = tmp_path / "r.mcap"
    with Recorder(path) as rec:
        for i in range(101):  # 100 Hz for exactly 1 s
            rec.write(ATTITUDE.topic, 10**18 + i * 10_000_000, _attitude(i))
    s = summarize(path)
    assert s.topics[ATTITUDE.topic].count == 101
    assert s.topics[ATTITUDE.topic].rate_hz == pytest.approx(100.0)
    assert s.duration_s == pytest.approx(1.0)


def test_not_mcap_is_refused(tmp_path: Path) -> None:
    bad = tmp_path / "x.mcap"
    bad.write_bytes(b"hello world, not a log")
    with pytest.raises(LogError, match="not an MCAP"):
        summarize(bad)
    with pytest.raises(LogError, match="cannot open"):
        summarize(tmp_path / "missing.mcap")


_WRITER = """
import sys, time
from coaxgcs.recorder import Recorder
from replay.schema import ATTITUDE
rec = Recorder(sys.argv[1])
print("started", flush=True)
i = 0
while True:
    now = time.time_ns()
    rec.write(ATTITUDE.topic, now, {"vehicle_time_s": i * 0.004, "roll_rad": 0.0,
                                    "pitch_rad": 0.0, "yaw_rad": 0.0})
    i += 1
    time.sleep(0.004)
"""


@pytest.mark.slow
def test_kill_9_loses_at_most_one_second_and_repair_makes_it_valid(tmp_path: Path) -> None:
    path = tmp_path / "killed.mcap"
    proc = subprocess.Popen(
        [sys.executable, "-c", _WRITER, str(path)], stdout=subprocess.PIPE, text=True
    )
    assert proc.stdout is not None and proc.stdout.readline().strip() == "started"
    time.sleep(2.5)
    kill_ns = time.time_ns()
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    with path.open("rb") as fh, pytest.raises(Exception):  # noqa: B017 - any refusal will do
        list(make_reader(fh).iter_messages())
    s = summarize(path)
    assert not s.complete
    n = s.topics[ATTITUDE.topic].count
    assert s.end_ns is not None
    assert kill_ns - s.end_ns <= 1_000_000_000, kill_ns - s.end_ns
    assert n > 200  # 2.5 s at ~250 Hz minus at most a second
    report = repair(path, in_place=True)
    assert report.messages == n and not report.was_complete
    assert (tmp_path / "killed.mcap.bak").exists()
    with path.open("rb") as fh:
        assert sum(1 for _ in make_reader(fh).iter_messages()) == n
    assert summarize(path).complete
