"""The link against the real SITL over loopback: reconnection after restarts, and signing."""

from __future__ import annotations

import queue
import threading
import time
from pathlib import Path
from typing import Any

import pytest

from coaxgcs.errors import LinkError
from coaxgcs.link.protocol import LinkConfig
from coaxgcs.link.runner import LinkRunner
from coaxgcs.link.signing import load_key
from coaxgcs.params.client import ParamConfig
from coaxgcs.sitl.launcher import SitlProcess
from coaxgcs.wire.events import IntervalRequestResult, LinkLost, LinkRegained

pytestmark = pytest.mark.slow


def _wait_for(q: queue.SimpleQueue[tuple[int, Any]], kind: type, timeout_s: float) -> Any:
    deadline = time.monotonic() + timeout_s
    seen = []
    while time.monotonic() < deadline:
        try:
            _, event = q.get(timeout=max(0.01, deadline - time.monotonic()))
        except queue.Empty:
            break
        if isinstance(event, kind):
            return event
        seen.append(type(event).__name__)
    raise AssertionError(f"no {kind.__name__} within {timeout_s} s (events: {seen})")


def _attitude_times(runner: LinkRunner, frames: int, timeout_s: float) -> list[int]:
    """``time_boot_ms`` of ``frames`` ATTITUDE messages, from 0.2 s of vehicle time after the
    first one heard (frames sent before the last interval answer may still be at the old
    rate)."""
    first: list[int] = []
    kept: list[int] = []
    done = threading.Event()

    def record(msg: Any, _ns: int) -> None:
        if msg.get_type() != "ATTITUDE" or done.is_set():
            return
        first[:] = first or [msg.time_boot_ms]
        if msg.time_boot_ms >= first[0] + 200:
            kept.append(msg.time_boot_ms)
            if len(kept) == frames:
                done.set()

    runner.add_listener(record)
    try:
        assert done.wait(timeout_s), f"{len(kept)} ATTITUDE frames in {timeout_s} s"
    finally:
        runner.remove_listener(record)
    return kept


@pytest.mark.parametrize("sitl_link", ["udpin:127.0.0.1:0", "tcpin:127.0.0.1:0"])
def test_link_lost_and_regained_after_a_sitl_restart(sitl_link: str) -> None:
    config = LinkConfig(link_timeout_s=1.0)
    sitl = SitlProcess(sitl_link, speedup=1.0)
    with sitl:
        runner = LinkRunner(sitl.gcs_link, link_config=config)
        # Subscribed before the link thread starts: on loopback the first interval requests can
        # be answered before this thread gets to run again.
        events = runner.subscribe()
        with runner:
            found = runner.wait_for_vehicle(10.0)
            assert (found.system_id, found.component_id) == (1, 1)
            assert _wait_for(events, IntervalRequestResult, 5.0).accepted
            sitl.kill()
            lost = _wait_for(events, LinkLost, 5.0)
            assert lost.silence_s >= 1.0 and not runner.link_up
            sitl.start()  # same port: a restarted vehicle, not a new one
            regained = _wait_for(events, LinkRegained, 10.0)
            assert regained.outage_s > 0 and runner.link_up
            # the restarted vehicle forgot the intervals: they are asked again and granted
            assert _wait_for(events, IntervalRequestResult, 5.0).accepted
            assert runner.protocol.reconnects == 1
            if sitl_link.startswith("tcpin"):
                assert runner.opened >= 2  # the TCP connection itself was opened again
                return  # the rates after a regain are measured once, on UDP
            # ATTITUDE flows again at the requested 100 Hz, judged on the vehicle's clock
            boot_ms = _attitude_times(runner, frames=151, timeout_s=20.0)
            assert 150 / ((boot_ms[-1] - boot_ms[0]) / 1e3) == pytest.approx(100.0, rel=0.1)


def _key_file(tmp_path: Path, name: str, text: str) -> Path:
    p = tmp_path / name
    p.write_text(text + "\n")
    return p


def test_signing_with_the_same_key_and_refusal_with_another(tmp_path: Path) -> None:
    good = _key_file(tmp_path, "good.key", "correct horse battery staple")
    other = _key_file(tmp_path, "other.key", "a" * 64)
    with SitlProcess("udpin:127.0.0.1:0", speedup=1.0, signing_key=good) as sitl:
        signed = []
        with LinkRunner(sitl.gcs_link, signing_key=load_key(good)) as runner:
            runner.add_listener(lambda msg, _ns: signed.append(msg.get_signed()))
            runner.wait_for_vehicle(10.0)
            # a signed command round trip: the vehicle accepts our signed PARAM_REQUEST_READ
            assert runner.read_param("MPC_N").value == 4.0
            time.sleep(0.5)
            assert signed and all(signed)
            assert runner.health().bad_signature_total == 0
        with LinkRunner(sitl.gcs_link, signing_key=load_key(other)) as runner:
            with pytest.raises(LinkError, match=r"bad signature.*signing keys"):
                runner.wait_for_vehicle(5.0)
            assert runner.protocol.bad_signature > 0 and runner.vehicle is None
        # no key at all: the vehicle's signed frames are heard, our unsigned commands ignored
        quick = ParamConfig(attempts=1, list_idle_s=0.3)
        with LinkRunner(sitl.gcs_link, param_config=quick) as runner:
            runner.wait_for_vehicle(5.0)
            done = runner.pull_params(timeout_s=10.0)
            assert not done.complete and done.total == 0
            assert runner.vehicle_signs and "--signing-key" in runner.signing_hint()


def test_serial_link_found_again_after_the_device_is_replugged(tmp_path: Path) -> None:
    # A stable name pointing at whichever device is plugged in, as /dev/serial/by-id/ does.
    stable = tmp_path / "ttyVEHICLE"
    config = LinkConfig(link_timeout_s=1.0)
    sitl = SitlProcess("pty", speedup=1.0)
    with sitl:
        assert sitl.serial_device is not None
        stable.symlink_to(sitl.serial_device)
        with LinkRunner(f"{stable},115200", link_config=config) as runner:
            events = runner.subscribe()
            runner.wait_for_vehicle(10.0)
            sitl.kill()  # unplugged: the device disappears
            _wait_for(events, LinkLost, 5.0)
            deadline = time.monotonic() + 5.0
            while runner.last_error is None and time.monotonic() < deadline:
                time.sleep(0.05)  # the link thread's next attempt to reopen
            assert runner.last_error is not None, runner.opened  # reopening fails while unplugged
            sitl.start()  # plugged in again, maybe under another /dev/pts number
            assert sitl.serial_device is not None
            stable.unlink()
            stable.symlink_to(sitl.serial_device)
            regained = _wait_for(events, LinkRegained, 15.0)
            assert regained.outage_s > 0, (runner.last_error, sitl.serial_device)
            assert runner.opened >= 2
