"""A minimal pymavlink ground station for the SITL tests: connect, command, parameters, collect."""

from __future__ import annotations

import socket
import time
from typing import Any

from coaxgcs.sitl.launcher import SitlProcess, SitlThread
from coaxgcs.wire.codec import mavlink, mavutil, quaternion_from_euler

GCS_SYS, GCS_COMP = 255, 190


def connect(sitl: SitlProcess | SitlThread, timeout_s: float = 10.0, **kw: Any) -> Any:
    """A pymavlink connection to ``sitl`` that has seen its heartbeat."""
    conn = mavutil.mavlink_connection(
        sitl.gcs_link, source_system=GCS_SYS, source_component=GCS_COMP, **kw
    )
    if isinstance(getattr(conn, "port", None), socket.socket):
        # flat-out SITLs send thousands of messages a second: room for a descheduled test
        conn.port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        conn.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        hb = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
        if hb is not None and hb.get_srcSystem() != GCS_SYS:
            conn.target_system = hb.get_srcSystem()
            conn.target_component = hb.get_srcComponent()
            return conn
    raise AssertionError("no HEARTBEAT from the SITL")


def wait_for(conn: Any, predicate: Any, timeout_s: float = 5.0) -> Any:
    """The first received message for which ``predicate(msg)`` is true (AssertionError if none)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        msg = conn.recv_match(blocking=True, timeout=0.2)
        if msg is not None and predicate(msg):
            return msg
    raise AssertionError("expected message did not arrive")


def command(conn: Any, cmd: int, *params: float, timeout_s: float = 5.0) -> int:
    """Send COMMAND_LONG and return the COMMAND_ACK result."""
    p = [float(x) for x in params] + [0.0] * (7 - len(params))
    conn.mav.command_long_send(conn.target_system, conn.target_component, cmd, 0, *p)
    ack = wait_for(conn, lambda m: m.get_type() == "COMMAND_ACK" and m.command == cmd, timeout_s)
    result: int = ack.result
    return result


def arm(conn: Any, force: bool = False) -> int:
    return command(conn, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, 21196 if force else 0)


def disarm(conn: Any) -> int:
    return command(conn, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0)


def set_mode(conn: Any, custom_mode: int) -> int:
    flag = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    return command(conn, mavlink.MAV_CMD_DO_SET_MODE, flag, custom_mode)


def _param_exchange(conn: Any, send: Any, name: str, timeout_s: float) -> Any:
    """Call ``send()`` every 0.5 s until a PARAM_VALUE for ``name`` comes back.

    The parameter protocol has a ground station re-send: a flat-out SITL floods a loaded test
    process, and a lost datagram is not the vehicle's refusal.
    """
    deadline = time.monotonic() + timeout_s
    while True:
        send()
        try:
            return wait_for(
                conn,
                lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == name,
                min(0.5, max(0.0, deadline - time.monotonic())),
            )
        except AssertionError:
            if time.monotonic() >= deadline:
                raise AssertionError(f"no PARAM_VALUE for {name}") from None


def set_param(conn: Any, name: str, value: float, timeout_s: float = 5.0) -> Any:
    """PARAM_SET and the PARAM_VALUE echo for ``name``."""

    def send() -> None:
        conn.mav.param_set_send(
            conn.target_system,
            conn.target_component,
            name.encode(),
            float(value),
            mavlink.MAV_PARAM_TYPE_REAL32,
        )

    return _param_exchange(conn, send, name, timeout_s)


def read_param(conn: Any, name: str, timeout_s: float = 5.0) -> Any:
    """PARAM_REQUEST_READ by name and the PARAM_VALUE."""

    def send() -> None:
        conn.mav.param_request_read_send(
            conn.target_system, conn.target_component, name.encode(), -1
        )

    return _param_exchange(conn, send, name, timeout_s)


def apply_controller(conn: Any) -> Any:
    """Set CTRL_REV to its value + 1 (the atomic controller apply); the echo."""
    rev = read_param(conn, "CTRL_REV").param_value
    return set_param(conn, "CTRL_REV", rev + 1, timeout_s=10.0)


def send_attitude_target(conn: Any, roll: float, pitch: float = 0.0, yaw: float = 0.0) -> None:
    conn.mav.set_attitude_target_send(
        0,
        conn.target_system,
        conn.target_component,
        mavlink.ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE,
        quaternion_from_euler(roll, pitch, yaw),
        0.0,
        0.0,
        0.0,
        0.0,
    )


def send_torques(conn: Any, roll: float, pitch: float = 0.0, yaw: float = 0.0) -> None:
    conn.mav.set_actuator_control_target_send(
        0,
        0,
        conn.target_system,
        conn.target_component,
        [roll, pitch, yaw, 0.0, 0.0, 0.0, 0.0, 0.0],
    )


def collect(conn: Any, sim_duration_s: float, wall_timeout_s: float = 30.0) -> list[Any]:
    """Every message received until ATTITUDE's vehicle time advanced by ``sim_duration_s``."""
    out: list[Any] = []
    t0: float | None = None
    deadline = time.monotonic() + wall_timeout_s
    while time.monotonic() < deadline:
        msg = conn.recv_match(blocking=True, timeout=0.2)
        if msg is None:
            continue
        out.append(msg)
        if msg.get_type() == "ATTITUDE":
            t = msg.time_boot_ms / 1000.0
            if t0 is None:
                t0 = t
            elif t - t0 >= sim_duration_s:
                return out
    raise AssertionError(f"did not see {sim_duration_s} s of vehicle time")


def of_type(msgs: list[Any], kind: str) -> list[Any]:
    return [m for m in msgs if m.get_type() == kind]


def quiet_streams(conn: Any, attitude_hz: float = 50.0, target_hz: float = 0.0) -> None:
    """Only ATTITUDE (at ``attitude_hz``), ATTITUDE_TARGET (``target_hz``) and SYS_STATUS: for
    flat-out runs, so a loaded test process does not fall behind the SITL."""
    for name, value in (("SR_SERVO", 0), ("SR_ATT_TARGET", target_hz), ("SR_CTRL", 0),
                        ("SR_ATTITUDE", attitude_hz)):  # fmt: skip
        set_param(conn, name, value)
