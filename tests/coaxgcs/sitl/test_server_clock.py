"""Where the SITL server places a received datagram on the vehicle's clock: at its kernel
arrival time, counted back from the moment it was read.

The clock here is scripted, so the process being descheduled between the start of a step and
the read of the socket (what a loaded machine does) is exact, not hoped for.
"""

from __future__ import annotations

import socket
from collections.abc import Iterator
from typing import Any

import pytest

from coaxgcs.sitl.config import load_sitl
from coaxgcs.sitl.links import Received
from coaxgcs.sitl.modes import MODE_OFFBOARD
from coaxgcs.sitl.server import MAX_LAG_S, SitlServer
from coaxgcs.sitl.vehicle import Vehicle
from coaxgcs.wire.codec import mavlink

_GCS = mavlink.MAVLink(None, 255, 190)


class ScriptedLink:
    """A link whose one readable descriptor (a real socket, for the selector) yields the
    datagrams given to :meth:`arrive`, with their ages."""

    description = "scripted"
    dropped_bytes = 0

    def __init__(self) -> None:
        self._ours, self._theirs = socket.socketpair()
        self._waiting: list[Received] = []

    def arrive(self, msg: Any, age_s: float) -> None:
        self._waiting.append((bytes(msg.pack(_GCS)), age_s, ("127.0.0.1", 14550)))
        self._theirs.send(b"x")  # readable

    def selectables(self) -> list[int]:
        return [self._ours.fileno()]

    def read(self, fd: int) -> list[Received]:
        self._ours.recv(4096)
        out, self._waiting = self._waiting, []
        return out

    def note_peer(self, source: object) -> None:
        pass

    def write(self, data: bytes) -> None:
        pass

    def pending_write(self) -> bool:
        return False

    def flush(self) -> None:
        pass

    def close(self) -> None:
        self._ours.close()
        self._theirs.close()


class ScriptedClock:
    """Returns the given wall times in turn."""

    def __init__(self, *times: float) -> None:
        self._times: Iterator[float] = iter(times)

    def __call__(self) -> float:
        return next(self._times)


def _command(vehicle: Vehicle, cmd: int, p1: float, p2: float = 0.0) -> None:
    msg = mavlink.MAVLink_command_long_message(1, 1, cmd, 0, p1, p2, 0, 0, 0, 0, 0)
    vehicle.receive(_GCS.decode(bytearray(msg.pack(_GCS))))


@pytest.mark.parametrize("descheduled_s", [0.0, 0.08])
def test_a_datagram_acts_at_its_arrival_even_when_the_read_came_late(
    descheduled_s: float,
) -> None:
    vehicle = Vehicle(load_sitl(), seed=1)
    _command(vehicle, mavlink.MAV_CMD_DO_SET_MODE, 1, MODE_OFFBOARD)
    _command(vehicle, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert vehicle.armed and vehicle.mode == MODE_OFFBOARD
    # The timeout outlasts the step, so the command's tick stays to be read.
    param = mavlink.MAVLink_param_set_message(1, 1, b"FS_OFFB_TO_MS", 1000, 6)
    vehicle.receive(_GCS.decode(bytearray(param.pack(_GCS))))
    assert vehicle.params.get_int("FS_OFFB_TO_MS") == 1000
    link = ScriptedLink()
    wall0, step_at = 100.0, 100.2  # 0.2 s behind at the step: caught up, not re-anchored
    assert step_at - wall0 < MAX_LAG_S
    read_at = step_at + descheduled_s
    server = SitlServer(vehicle, link, clock=ScriptedClock(wall0, read_at))
    sim0 = vehicle.time_s
    try:
        age_s = 0.1
        link.arrive(
            mavlink.MAVLink_set_actuator_control_target_message(0, 0, 1, 1, [0.05] + [0.0] * 7),
            age_s,
        )
        server._sync_selector()
        server._step(step_at)
    finally:
        link.close()
    arrived_sim_s = sim0 + (read_at - age_s - wall0)
    assert server.lag_resets == 0
    assert vehicle.last_offboard_tick == round(arrived_sim_s * vehicle.rate_hz)
    assert vehicle.time_s == pytest.approx(sim0 + step_at - wall0, abs=vehicle.dt_s)
