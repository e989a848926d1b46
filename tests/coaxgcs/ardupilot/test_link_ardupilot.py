"""The link on ArduPilot's SITL: its own messages decoded, 0 % loss on a clean link, modes named.

Timing is judged on the vehicle's clock (ATTITUDE.time_boot_ms), never on sleeps.
"""

from __future__ import annotations

import json
import threading
from pathlib import Path
from typing import Any

import pytest
from mcap.reader import make_reader

from coaxgcs.cli import main
from coaxgcs.contract.profiles import ARDUPILOT, profile_for_autopilot
from coaxgcs.link.protocol import LinkConfig
from coaxgcs.link.runner import LinkRunner
from coaxgcs.wire.codec import mavlink
from coaxgcs.wire.events import ModeChanged
from replay.schema import LINK_HEALTH, MAVLINK_RAW
from tests.coaxgcs.ardupilot.sitl import ArduPilotSitl

pytestmark = [pytest.mark.ardupilot, pytest.mark.e2e, pytest.mark.slow]

ARDUPILOT_ONLY = {"AHRS", "AHRS2", "MEMINFO", "SIMSTATE", "WIND", "EKF_STATUS_REPORT"}
RATES = {"ATTITUDE": 50.0, **{name: 4.0 for name in ARDUPILOT_ONLY}}


class _Watch:
    """Message names seen from the vehicle, and the vehicle's clock from ATTITUDE."""

    def __init__(self) -> None:
        self.names: set[str] = set()
        self.boot_ms: list[int] = []
        self.enough = threading.Event()

    def __call__(self, msg: Any, _ground_ns: int) -> None:
        self.names.add(msg.get_type())
        if msg.get_type() == "ATTITUDE":
            self.boot_ms.append(msg.time_boot_ms)
            if self.boot_ms[-1] - self.boot_ms[0] >= 10_000 and self.names >= ARDUPILOT_ONLY:
                self.enough.set()


def test_ardupilot_messages_decode_and_a_clean_link_loses_nothing(
    ardupilot: ArduPilotSitl,
) -> None:
    runner = LinkRunner(ardupilot.link, link_config=LinkConfig(intervals_hz=dict(RATES)))
    watch = _Watch()
    runner.add_listener(watch)
    with runner:
        found = runner.wait_for_vehicle(60.0)
        assert found.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
        assert found.mav_type == mavlink.MAV_TYPE_COAXIAL
        assert profile_for_autopilot(found.autopilot) is ARDUPILOT
        assert watch.enough.wait(120.0), sorted(watch.names)  # 10 s of the vehicle's clock
        health = runner.health()
    assert watch.names >= ARDUPILOT_ONLY and not any(n.startswith("UNKNOWN") for n in watch.names)
    assert runner.protocol.sequence.received > 500
    assert health.seq_lost_total == 0 and health.seq_loss_percent == 0.0


def test_modes_by_name(ardupilot: ArduPilotSitl) -> None:
    runner = LinkRunner(ardupilot.link, link_config=LinkConfig(intervals_hz={}))
    events = runner.subscribe()
    with runner:
        found = runner.wait_for_vehicle(60.0)
        names: list[str] = []
        for target in ("GUIDED_NOGPS", "LAND", "STABILIZE"):
            runner.command_long(mavlink.MAV_CMD_DO_SET_MODE, *ARDUPILOT.mode_command(target))
            shown = None
            while shown != target:  # the heartbeats after the command, by name
                _, event = events.get(timeout=30.0)
                if isinstance(event, ModeChanged):
                    shown = ARDUPILOT.mode_name(event.custom_mode, found.mav_type)
                    names.append(shown)
    # each switch was seen in the heartbeat by its name (the loop waits for it, else times out)
    assert [n for n in names if n in ("GUIDED_NOGPS", "LAND")][-2:] == ["GUIDED_NOGPS", "LAND"]
    assert names[-1] == "STABILIZE", names
    assert not any(name.startswith("custom") for name in names), names


def test_record_shows_no_loss_and_the_real_senders(
    ardupilot: ArduPilotSitl, tmp_path: Path
) -> None:
    log = tmp_path / "ardupilot.mcap"
    rates = [f"--rate={name}={hz:g}" for name, hz in RATES.items()]
    code = main(["record", "--connect", ardupilot.link, "--log", str(log), "--duration", "15",
                 "--timeout", "60", "--no-params", "--quiet", *rates])  # fmt: skip
    assert code == 0
    health: list[dict[str, Any]] = []
    senders: dict[str, set[tuple[int, int]]] = {}
    with log.open("rb") as fh:
        for _schema, channel, message in make_reader(fh).iter_messages():
            if channel.topic == LINK_HEALTH.topic:
                health.append(json.loads(message.data))
            elif channel.topic == MAVLINK_RAW.topic:
                raw = json.loads(message.data)
                if raw["direction"] == "rx":
                    key = (raw["system_id"], raw["component_id"])
                    senders.setdefault(raw["msg_name"], set()).add(key)
    assert health and health[-1]["seq_lost_total"] == 0 and health[-1]["seq_loss_percent"] == 0
    for name in ARDUPILOT_ONLY:
        assert senders.get(name) == {(1, 1)}, (name, senders.get(name))
