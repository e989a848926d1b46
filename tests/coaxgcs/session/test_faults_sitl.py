"""Faults of a flight-test day against the real SITL over loopback UDP (issue 10, items 3-5).

- the link black-holed mid-card: the vehicle ends in HOLD and disarmed, confirmed by itself;
- the ``fly`` process stopped (SIGSTOP) mid-card: no command computed from an over-age sample
  reaches the vehicle, and the stale counter says what was skipped;
- another client cuts the ATTITUDE rate mid-card: the loop notices, re-requests, and recovers
  or aborts to HOLD, never diverges.

Timing is judged on the vehicle's clock (``time_boot_ms``) and by events, not by sleeps.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Any

import pytest

from coaxgcs.config import CONFIG_DIR, from_mapping
from coaxgcs.link.runner import LinkRunner
from coaxgcs.recorder.repair import read_messages, summarize
from coaxgcs.session.card import StepCard
from coaxgcs.session.flight import FlightSetup, fly, load_setup
from coaxgcs.sitl.launcher import SitlProcess
from coaxgcs.sitl.modes import MODE_HOLD
from tests.coaxgcs.link.lossy_relay import LossyUdpRelay

pytestmark = [pytest.mark.slow, pytest.mark.e2e]

SHORT = CONFIG_DIR / "cards" / "short-roll-step.toml"


def _sitl(tmp_path: Path, link: str) -> SitlProcess:
    parm = tmp_path / "sitl.parm"
    parm.write_text("FS_OFFB_TO_MS 300\n")  # as test_flight_sitl: a loaded 2-core machine
    return SitlProcess(link, speedup=1.0, params_file=parm)


def _card() -> StepCard:
    return from_mapping(
        StepCard,
        {
            "name": "faults",
            "settle_s": 0.5,
            "limits": {"max_link_silence_s": 0.3, "max_abs_roll_deg": 15.0},
            "roll": [
                {"kind": "step", "angle_deg": 5.0, "duration_s": 2.0},
                {"kind": "step", "angle_deg": 0.0, "duration_s": 2.0},
            ],
        },
    )


def _setup(log: Path) -> FlightSetup:
    s = load_setup(SHORT, log_path=log, sitl=True)
    return FlightSetup(_card(), SHORT, s.airframe, s.controller, log, None, True)


def _events(log: Path) -> list[tuple[int, dict[str, Any]]]:
    return [(t, rec) for _, t, rec in read_messages(log, "/events")]


def _vehicle_heartbeat(port: int) -> Any:
    """The vehicle's own next heartbeat, heard through the relay by a fresh client."""
    with LinkRunner(f"udpout:127.0.0.1:{port}") as link:
        beats: list[Any] = []
        link.add_listener(lambda m, _ns: beats.append(m) if m.get_type() == "HEARTBEAT" else None)
        link.wait_for_vehicle(10.0)
        deadline = time.monotonic() + 5.0
        while not beats and time.monotonic() < deadline:
            time.sleep(0.05)
        assert beats, "no heartbeat from the vehicle"
        return beats[-1]


def _fly_through_outage(relay: LossyUdpRelay, log: Path, outage_s: float) -> tuple[float, ...]:
    """One card with the link black-holed for ``outage_s`` once running; the fault figures:
    detection (last ATTITUDE to abort), abort to confirmed safe, regain to confirmed safe."""
    cut = threading.Event()
    back: list[float] = []

    def restore() -> None:
        relay.loss = 0.0
        back.append(time.time())

    def on_status(line: str) -> None:
        if line.startswith("running") and not cut.is_set():
            cut.set()
            relay.loss = 1.0  # both ways, for outage_s
            threading.Timer(outage_s, restore).start()

    result = fly(f"udpout:127.0.0.1:{relay.gcs_port}", _setup(log), on_status=on_status)
    assert cut.is_set() and back, "the outage never happened"
    assert result.outcome == "aborted" and "link lost" in result.reason, result.reason
    assert result.safe_confirmed, result.safe_state
    assert result.safe_state.startswith("vehicle confirmed HOLD + disarmed at +")
    # The vehicle says so itself, to a client that was not part of the flight.
    beat = _vehicle_heartbeat(relay.gcs_port)
    assert beat.custom_mode == MODE_HOLD and not beat.base_mode & 128
    assert summarize(log).complete
    events = _events(log)
    abort_t = next(t for t, rec in events if rec["kind"] == "abort")
    done_t = next(t for t, rec in events if rec["kind"] == "disarmed")
    last_att = max(t for _, t, _ in read_messages(log, "/vehicle/attitude") if t < abort_t)
    return (abort_t - last_att) / 1e9, (done_t - abort_t) / 1e9, done_t / 1e9 - back[0]


@pytest.mark.parametrize("outage_s", [1.0, 2.0])
def test_link_blackholed_mid_card_ends_confirmed_hold_and_disarmed(
    tmp_path: Path, outage_s: float
) -> None:
    link = "udpout:127.0.0.1:{}"
    with LossyUdpRelay(loss=0.0) as relay, _sitl(tmp_path, link.format(relay.vehicle_port)):
        figures = [_fly_through_outage(relay, tmp_path / f"bh{k}.mcap", outage_s) for k in range(3)]
    for detect, safe, after_back in figures:
        print(
            f"outage {outage_s:g} s: detected {detect:.2f} s after the last ATTITUDE, "
            f"confirmed safe {safe:.2f} s after the abort, {after_back:.2f} s after regain"
        )
        assert detect > 0.3 and after_back >= 0.0
