#!/usr/bin/env python3
"""The MCAP recorder: sustained throughput with the program's own schemas, and drops at 250 Hz.

1. Throughput: one producer thread writes a telemetry mix (attitude, rates, servo outputs, link
   health and the raw frame of each) as fast as it can; messages/s is counted from the first
   write to the file being finished (so the writer thread's backlog is included), median of runs.
2. Live: the SITL streams ATTITUDE, SERVO_OUTPUT_RAW and ATTITUDE_TARGET at 250 Hz for
   ``--seconds`` (30 by default) through the real link runner into the recorder; the drops the
   recorder counted are reported, with the rates achieved.

The last line is JSON: ``{"recorder_msgs_per_s": ..., "drops_250hz": ...}`` and more.
Target: >= 20,000 msgs/s and zero drops.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from coaxgcs.recorder.topics import raw_frame_record, telemetry_records  # noqa: E402
from coaxgcs.recorder.writer import Recorder  # noqa: E402
from coaxgcs.wire.codec import mavlink  # noqa: E402
from replay.schema import LINK_HEALTH  # noqa: E402


def _frames(n: int) -> list[tuple[str, dict[str, object]]]:
    """``n`` records of the program's own topics, from real packed MAVLink messages."""
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    out: list[tuple[str, dict[str, object]]] = []
    i = 0
    while len(out) < n:
        att = mavlink.MAVLink_attitude_message(i * 4, 0.01 * i, -0.02, 0.3, 0.1, 0.2, 0.3)
        servo = mavlink.MAVLink_servo_output_raw_message(
            i * 4000, 0, 1540, 1520, 1560, 1500, 0, 0, 0, 0
        )
        for msg in (att, servo):
            msg.pack(mav)
            out += telemetry_records(msg)
            out.append(raw_frame_record("rx", msg))
        if i % 50 == 0:
            out.append((LINK_HEALTH.topic, {"link_up": 1, "heartbeat_age_s": 0.3,
                                            "rx_msgs_per_s": 300.0, "seq_lost_total": 0,
                                            "bad_crc_total": 0, "bad_signature_total": 0,
                                            "latency_s": 0.001}))  # fmt: skip
        i += 1
    return out[:n]


def throughput(n: int, runs: int, tmp: Path) -> list[float]:
    """Messages per second, one value per run."""
    records = _frames(n)
    rates = []
    for k in range(runs):
        rec = Recorder(tmp / f"throughput-{k}.mcap", max_queued=n + 10)
        t0 = time.perf_counter()
        base = time.time_ns()
        for j, (topic, record) in enumerate(records):
            rec.write(topic, base + j * 1000, record)
        stats = rec.close()
        dt = time.perf_counter() - t0
        assert stats.written == n and stats.dropped == 0, stats
        rates.append(n / dt)
    return rates


def live(seconds: float, tmp: Path) -> dict[str, float]:
    """Record the SITL's 250 Hz telemetry for ``seconds``; drops and achieved rates."""
    from coaxgcs.link.protocol import LinkConfig
    from coaxgcs.link.runner import LinkRunner
    from coaxgcs.recorder.repair import summarize
    from coaxgcs.recorder.tap import record_link
    from coaxgcs.sitl.launcher import SitlProcess
    from replay.schema import ATTITUDE, ATTITUDE_TARGET, SERVO_OUTPUT

    rates = {"ATTITUDE": 250.0, "SERVO_OUTPUT_RAW": 250.0, "ATTITUDE_TARGET": 250.0}
    path = tmp / "live-250hz.mcap"
    rec = Recorder(path)
    with SitlProcess("udpin:127.0.0.1:0", speedup=1.0) as sitl:
        runner = LinkRunner(sitl.gcs_link, link_config=LinkConfig(intervals_hz=rates))
        record_link(runner, rec)
        with runner:
            runner.wait_for_vehicle(15.0)
            time.sleep(1.0)  # intervals granted
            t0 = time.time_ns()
            time.sleep(seconds)
            t1 = time.time_ns()
            health = runner.health()
    stats = rec.close()
    s = summarize(path)

    def hz(topic: str) -> float:
        from coaxgcs.recorder.repair import read_messages

        n = sum(1 for _, t, _ in read_messages(path, topic) if t0 <= t < t1)
        return n / ((t1 - t0) / 1e9)

    return {
        "drops": float(stats.dropped),
        "written": float(stats.written),
        "attitude_hz": hz(ATTITUDE.topic),
        "servo_hz": hz(SERVO_OUTPUT.topic),
        "attitude_target_hz": hz(ATTITUDE_TARGET.topic),
        "seq_lost": float(health.seq_lost_total),
        "file_bytes": float(path.stat().st_size),
        "messages_in_file": float(s.message_count),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--messages", type=int, default=100_000)
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--seconds", type=float, default=30.0)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="coaxgcs-bench-") as d:
        tmp = Path(d)
        rates = throughput(args.messages, args.runs, tmp)
        median = statistics.median(rates)
        print(f"throughput: {', '.join(f'{r:,.0f}' for r in rates)} msgs/s "
              f"(median {median:,.0f}, {args.messages:,} messages per run)")  # fmt: skip
        lv = live(args.seconds, tmp)
        print(f"live 250 Hz for {args.seconds:g} s: {lv['drops']:.0f} drops, "
              f"{lv['written']:.0f} written, ATTITUDE {lv['attitude_hz']:.1f} Hz, "
              f"SERVO_OUTPUT_RAW {lv['servo_hz']:.1f} Hz, ATTITUDE_TARGET "
              f"{lv['attitude_target_hz']:.1f} Hz, {lv['seq_lost']:.0f} frames lost on the link, "
              f"{lv['file_bytes'] / 1e6:.1f} MB")  # fmt: skip
    print(
        json.dumps(
            {
                "recorder_msgs_per_s": round(median),
                "recorder_msgs_per_s_runs": [round(r) for r in rates],
                "drops_250hz": int(lv["drops"]),
                "live_seconds": args.seconds,
                "live_attitude_hz": round(lv["attitude_hz"], 1),
                "live_servo_hz": round(lv["servo_hz"], 1),
                "live_attitude_target_hz": round(lv["attitude_target_hz"], 1),
                "live_seq_lost": int(lv["seq_lost"]),
                "machine": f"{platform.machine()} {platform.processor() or ''}".strip(),
                "python": platform.python_version(),
            }
        )
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
