"""``coaxgcs record`` against the real SITL: every topic at its rate; kill -9, repair, read back."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader

from coaxgcs.cli import main
from coaxgcs.recorder import repair, summarize
from coaxgcs.recorder.repair import read_messages
from coaxgcs.sitl.launcher import SitlProcess
from replay.schema import (
    ATTITUDE,
    ATTITUDE_TARGET,
    EVENTS,
    HEARTBEAT,
    LINK_HEALTH,
    MAVLINK_RAW,
    META_PARAMS,
    META_RECORDING,
    PARAM_CHANGES,
    RATES,
    SERVO_OUTPUT,
    SYS_STATUS,
)

pytestmark = pytest.mark.slow


def _record(connect: str, log: Path, *extra: str) -> subprocess.Popen[str]:
    cmd = [sys.executable, "-m", "coaxgcs.cli", "record", "--connect", connect, "--log", str(log)]
    return subprocess.Popen(
        [*cmd, *extra], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )


def _rate(log: Path, topic: str, skip_s: float = 1.0) -> float:
    """Messages per second of ``topic`` after the first ``skip_s`` (intervals being granted),
    on the log's (ground) time: for the topics with no vehicle time."""
    times = [t for _, t, _ in read_messages(log, topic)]
    times = [t for t in times if t >= times[0] + skip_s * 1e9]
    return (len(times) - 1) / ((times[-1] - times[0]) / 1e9)


def _vehicle_rate(log: Path, topic: str, skip_s: float = 1.0) -> float:
    """Messages per second of ``topic`` on the vehicle's clock, after its first ``skip_s``."""
    times = [rec["vehicle_time_s"] for _, _, rec in read_messages(log, topic)]
    times = [t for t in times if t >= times[0] + skip_s]
    return (len(times) - 1) / (times[-1] - times[0])


def test_record_finds_every_topic_at_the_expected_rates(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    log = tmp_path / "rec.mcap"
    with SitlProcess("udpin:127.0.0.1:0", speedup=1.0) as sitl:
        # the real command line, in this process (the kill -9 test below runs it as a program)
        code = main(["record", "--connect", sitl.gcs_link, "--log", str(log), "--duration", "3"])
    err = capsys.readouterr().err
    assert code == 0, err
    assert "link UP" in err and "dropped" in err  # the status line was printed
    with log.open("rb") as fh:  # a finished file: the indexed reader takes it
        summary = make_reader(fh).get_summary()
    assert summary is not None and summary.statistics is not None
    s = summarize(log)
    assert s.complete
    counts = {t: s.topics[t].count for t in s.topics}
    for spec in (ATTITUDE, RATES, SERVO_OUTPUT, ATTITUDE_TARGET, HEARTBEAT, SYS_STATUS,
                 LINK_HEALTH, EVENTS, PARAM_CHANGES, MAVLINK_RAW):  # fmt: skip
        assert counts.get(spec.topic, 0) > 0, spec.topic
    assert _vehicle_rate(log, ATTITUDE.topic) == pytest.approx(100.0, rel=0.05)
    assert _vehicle_rate(log, SERVO_OUTPUT.topic) == pytest.approx(100.0, rel=0.05)
    assert _rate(log, HEARTBEAT.topic, skip_s=0.0) == pytest.approx(1.0, rel=0.3)
    assert _rate(log, LINK_HEALTH.topic, skip_s=0.0) == pytest.approx(2.0, rel=0.3)
    assert counts[ATTITUDE.topic] == counts[RATES.topic]
    # the raw channel holds every frame both ways; rx frames are at least the decoded ones
    raw = [(t, d) for _, t, d in read_messages(log, MAVLINK_RAW.topic)]
    directions = {d["direction"] for _, d in raw}
    assert directions == {"rx", "tx"}
    # Frames heard before the vehicle's first heartbeat are raw only (whose they are is not
    # known yet); from the first decoded one on, raw and decoded match one for one.
    first_decoded = next(read_messages(log, ATTITUDE.topic))[1]
    rx_att = [t for t, d in raw if d["direction"] == "rx" and d["msg_name"] == "ATTITUDE"]
    assert sum(1 for t in rx_att if t >= first_decoded) == counts[ATTITUDE.topic]
    assert any(d["msg_name"] == "COMMAND_LONG" for _, d in raw if d["direction"] == "tx")
    # vehicle time is a field, log time is ground Unix time
    (_, t0, first), *_ = list(read_messages(log, ATTITUDE.topic))
    assert abs(t0 / 1e9 - time.time()) < 60 and first["vehicle_time_s"] < 60
    meta = s.metadata
    assert meta[META_RECORDING]["sitl"] == "true"
    assert meta[META_RECORDING]["connection"] == sitl.gcs_link
    assert meta[META_RECORDING]["vehicle_system_id"] == "1"
    assert float(meta[META_PARAMS]["MPC_N"]) == 4.0
    health = [d for _, _, d in read_messages(log, LINK_HEALTH.topic)]
    assert health[-1]["link_up"] == 1 and health[-1]["latency_s"] is not None
    assert json.loads(json.dumps(health[-1]))["attitude_hz"] > 80


def test_kill_9_of_record_then_repair_and_read_back(tmp_path: Path) -> None:
    log = tmp_path / "killed.mcap"
    with SitlProcess("udpin:127.0.0.1:0", speedup=1.0) as sitl:
        proc = _record(sitl.gcs_link, log, "--quiet")
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:  # wait until 150 attitudes are on disk (an event)
            if log.exists() and log.stat().st_size > 20_000:
                topics = summarize(log).topics
                if ATTITUDE.topic in topics and topics[ATTITUDE.topic].count > 150:
                    break
            time.sleep(0.1)
        kill_ns = time.time_ns()
        os.kill(proc.pid, signal.SIGKILL)
        proc.communicate(timeout=10)
    assert proc.returncode == -signal.SIGKILL
    s = summarize(log)
    assert not s.complete and s.end_ns is not None
    assert (kill_ns - s.end_ns) / 1e9 <= 1.0  # at most a second lost
    n = s.message_count
    assert s.topics[ATTITUDE.topic].count > 100
    report = repair(log, in_place=True)
    assert report.messages == n and not report.was_complete
    with log.open("rb") as fh:
        reader = make_reader(fh)
        assert sum(1 for _ in reader.iter_messages()) == n
        assert {m.name for m in reader.iter_metadata()} >= {META_RECORDING}
    out = subprocess.run(
        [sys.executable, "-m", "coaxgcs.cli", "log", "info", str(log)],
        capture_output=True, text=True, timeout=30,
    )  # fmt: skip
    assert out.returncode == 0 and "complete" in out.stdout and ATTITUDE.topic in out.stdout
