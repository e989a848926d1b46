"""Recording is a tap on the link (issue 11 item 4): attached, detached and handed over between
logs mid-session, as the console does when a card opens its own log, against the real SITL."""

from __future__ import annotations

import threading
from pathlib import Path

import pytest

from coaxgcs.link.protocol import LinkConfig
from coaxgcs.link.runner import LinkRunner
from coaxgcs.recorder.repair import read_messages, summarize
from coaxgcs.recorder.tap import LinkRecording, record_link
from coaxgcs.recorder.writer import Recorder
from coaxgcs.sitl.launcher import SitlProcess
from coaxgcs.wire.events import IntervalRequestResult
from replay.schema import ATTITUDE, MAVLINK_RAW, META_RECORDING, PARAM_CHANGES

pytestmark = pytest.mark.e2e


def _on_link_thread(link: LinkRunner, fn: object) -> None:
    done = threading.Event()

    def run(_now: float) -> None:
        fn()  # type: ignore[operator]
        done.set()

    link.call_soon(run)
    assert done.wait(5.0)


def _attitude_boot_times(log: Path) -> list[float]:
    return [rec["vehicle_time_s"] for _, _, rec in read_messages(log, ATTITUDE.topic)]


def test_a_log_handed_over_mid_session_has_no_gap_and_no_overlap(tmp_path: Path) -> None:
    first, second = Recorder(tmp_path / "first.mcap"), Recorder(tmp_path / "second.mcap")
    rates = {"ATTITUDE": 50.0}
    with SitlProcess("udpin:127.0.0.1:0", speedup=1.0) as sitl:
        link = LinkRunner(sitl.gcs_link, link_config=LinkConfig(intervals_hz=rates))
        tap = record_link(link, first, sitl="true")
        assert link.taps == (tap,)
        events = link.subscribe()  # before the link starts: the answer can come at once
        with link:
            link.wait_for_vehicle(15.0)
            while not isinstance(answer := events.get(timeout=10.0)[1], IntervalRequestResult):
                pass  # the hand-over below is judged on the 50 Hz asked for, not the boot rate
            assert answer.message == "ATTITUDE" and answer.accepted
            link.unsubscribe(events)
            seen = threading.Semaphore(0)

            def count(msg: object, _ns: int) -> None:
                if getattr(msg, "get_type", lambda: "")() == "ATTITUDE":
                    seen.release()

            link.add_listener(count)
            for _ in range(50):  # one second of ATTITUDE into the first log
                assert seen.acquire(timeout=5.0)
            handover = LinkRecording(second)

            def hand_over() -> None:
                tap.detach()
                handover.attach(link)

            _on_link_thread(link, hand_over)
            assert link.taps == (handover,)
            for _ in range(50):
                assert seen.acquire(timeout=5.0)
            _on_link_thread(link, handover.detach)
            assert link.taps == ()
            link.remove_listener(count)
    first.close()
    second.close()
    a = _attitude_boot_times(tmp_path / "first.mcap")
    b = _attitude_boot_times(tmp_path / "second.mcap")
    assert len(a) >= 45 and len(b) >= 45
    # The hand-over happened on the link thread between two messages: the second log starts
    # with the very next ATTITUDE (one 20 ms period on the vehicle clock), none is in both.
    assert b[0] > a[-1]
    assert b[0] - a[-1] == pytest.approx(0.02, abs=0.002)
    # The log joined mid-session still says which vehicle it recorded.
    meta = summarize(tmp_path / "second.mcap").metadata[META_RECORDING]
    assert meta["vehicle_system_id"] == "1" and meta["connection"] == str(link.endpoint)
    assert summarize(tmp_path / "first.mcap").metadata[META_RECORDING]["sitl"] == "true"
    # Frames, not only telemetry, follow the tap: both logs have raw frames, in their own time.
    raw_b = [t for _, t, _ in read_messages(tmp_path / "second.mcap", MAVLINK_RAW.topic)]
    raw_a = [t for _, t, _ in read_messages(tmp_path / "first.mcap", MAVLINK_RAW.topic)]
    assert raw_a and raw_b and max(raw_a) <= min(raw_b)


def test_a_log_joined_mid_session_names_the_previous_value_the_link_knew(tmp_path: Path) -> None:
    # A console card's log is attached after the link read the parameter: its first change
    # still says what the value was before (the link's knowledge, as when the link recorded).
    first, second = Recorder(tmp_path / "first.mcap"), Recorder(tmp_path / "second.mcap")
    name = "SIM_NOISE_ANG"
    with SitlProcess("udpin:127.0.0.1:0", speedup=1.0) as sitl:
        link = LinkRunner(sitl.gcs_link)
        tap = record_link(link, first, sitl="true")
        with link:
            link.wait_for_vehicle(15.0)
            old = link.read_param(name).value
            new = old + 0.001
            handover = LinkRecording(second)

            def hand_over() -> None:
                tap.detach()
                handover.attach(link)

            _on_link_thread(link, hand_over)
            assert link.set_params({name: new})[name].ok
            _on_link_thread(link, handover.detach)
    first.close()
    second.close()
    changes = [rec for _, _, rec in read_messages(tmp_path / "second.mcap", PARAM_CHANGES.topic)]
    mine = [rec for rec in changes if rec["name"] == name]
    assert mine, changes
    assert mine[0]["value"] == pytest.approx(new, abs=1e-6)
    assert mine[0]["previous_value"] == pytest.approx(old, abs=1e-6)
