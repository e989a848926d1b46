"""The console's safing outside a card asks for the autopilot's own safe mode.

It sent this SITL's HOLD number (custom mode 3) to every vehicle: on ArduCopter that is AUTO.
A vehicle speaking ArduPilot's HEARTBEAT over real loopback (pymavlink on a UDP socket) hears
what the real :class:`LinkRunner` and :class:`ConsoleSafing` send it, and confirms LAND.
"""

from __future__ import annotations

import socket
import threading
import time

import pytest

from coaxgcs.console.safing_run import ConsoleSafing
from coaxgcs.contract.profiles import ARDUPILOT
from coaxgcs.link.protocol import LinkConfig
from coaxgcs.link.runner import LinkRunner
from coaxgcs.session.safing import Safing, SafingConfig
from coaxgcs.sitl.launcher import free_udp_port
from coaxgcs.wire.codec import mavlink

COPTER_AUTO = 3  # this SITL's HOLD number
LAND = ARDUPILOT.mode_command("LAND", mavlink.MAV_TYPE_COAXIAL)


class ArduPilotLikeVehicle:
    """Heartbeats as ArduCopter sends them (armed, GUIDED_NOGPS), mode changes as asked."""

    def __init__(self, gcs_port: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.gcs = ("127.0.0.1", gcs_port)
        self.mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        self.parser = mavlink.MAVLink(None)
        self.mode = ARDUPILOT.mode_command("GUIDED_NOGPS", mavlink.MAV_TYPE_COAXIAL)[1]
        self.armed = True
        self.set_modes: list[float] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def __enter__(self) -> ArduPilotLikeVehicle:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self.sock.close()

    def _send(self, msg: object) -> None:
        self.sock.sendto(msg.pack(self.mav), self.gcs)  # type: ignore[attr-defined]

    def _run(self) -> None:
        next_beat = 0.0
        while not self._stop.is_set():
            if time.monotonic() >= next_beat:
                next_beat = time.monotonic() + 0.1
                base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
                if self.armed:
                    base |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
                self._send(mavlink.MAVLink_heartbeat_message(
                    mavlink.MAV_TYPE_COAXIAL, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, base,
                    int(self.mode), mavlink.MAV_STATE_ACTIVE, 3,
                ))  # fmt: skip
            try:
                data = self.sock.recv(4096)
            except TimeoutError:
                continue
            for msg in self.parser.parse_buffer(data) or []:
                if msg.get_type() != "COMMAND_LONG":
                    continue
                if msg.command == mavlink.MAV_CMD_DO_SET_MODE:
                    self.set_modes.append(msg.param2)
                    self.mode = msg.param2
                elif msg.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM and msg.param1 == 0:
                    self.armed = False
                else:
                    continue
                self._send(mavlink.MAVLink_command_ack_message(
                    msg.command, mavlink.MAV_RESULT_ACCEPTED
                ))  # fmt: skip


@pytest.mark.e2e  # real UDP sockets on loopback
def test_console_safing_lands_an_ardupilot_vehicle_and_never_asks_for_auto() -> None:
    port = free_udp_port()
    done: list[Safing] = []
    link = LinkRunner(f"udpin:127.0.0.1:{port}", link_config=LinkConfig(intervals_hz={}))
    with link, ArduPilotLikeVehicle(port) as vehicle:
        link.wait_for_vehicle(5.0)
        safing = ConsoleSafing(
            link, disarm=False, config=SafingConfig(give_up_s=5.0), on_done=done.append
        ).start()
        assert safing.join(8.0)
    assert vehicle.set_modes and set(vehicle.set_modes) == {LAND[1]}
    assert COPTER_AUTO not in vehicle.set_modes
    assert done and done[0].confirmed
    assert "LAND" in done[0].summary and "HOLD" not in done[0].summary
