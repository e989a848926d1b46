"""The ground station's one door to pymavlink.

pymavlink chooses MAVLink 1 or 2 and the dialect from the environment at its first import, and
receiving a MAVLink 2 frame otherwise flips process-global state; :mod:`replay.mavlink` fixes
that environment before importing it (one set-up shared with the foreign-log readers), and every
ground-station module takes ``mavlink`` and ``mavutil`` from here.

The ground station decodes with ArduPilot's dialect, ``ardupilotmega``, a superset of common
(chosen in :mod:`replay.mavlink`; every connection's parser is built from ``mavutil.mavlink``):
with common alone ArduPilot's own messages (AHRS, AHRS2, MEMINFO, SIMSTATE, WIND,
EKF_STATUS_REPORT, ...) arrive as unknown frames without their sender or sequence number.
The frame header (:func:`frame_header`) is read from the bytes, so a frame that still does not
decode keeps its system, component and sequence. The autopilots' mode tables (ArduPilot's per
vehicle type, PX4's main/sub mode encoding) are pymavlink's, read through here as well.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Sequence
from typing import Any, NamedTuple

from controller.quaternion import euler_from_quaternion as euler_from_quaternion_array
from replay.mavlink import mavlink, mavutil

__all__ = [
    "FrameHeader",
    "ardupilot_mode_name",
    "ardupilot_mode_number",
    "autopilot_mode_name",
    "euler_from_quaternion",
    "frame_header",
    "mavlink",
    "mavutil",
    "message_header",
    "px4_mode_name",
    "px4_mode_setting",
    "quaternion_from_euler",
]

_V2_MARKER, _V1_MARKER = 0xFD, 0xFE


class FrameHeader(NamedTuple):
    """What a MAVLink frame's header says: sender, 8-bit sequence number, message id."""

    system: int
    component: int
    seq: int
    msg_id: int


def frame_header(frame: bytes | bytearray) -> FrameHeader | None:
    """The header of one whole MAVLink 1 or 2 frame (None: not the start of a frame).

    MAVLink 2: ``FD len incompat compat seq sys comp msgid[3]``; MAVLink 1:
    ``FE len seq sys comp msgid``.
    """
    if len(frame) >= 10 and frame[0] == _V2_MARKER:
        msg_id = frame[7] | frame[8] << 8 | frame[9] << 16
        return FrameHeader(frame[5], frame[6], frame[4], msg_id)
    if len(frame) >= 6 and frame[0] == _V1_MARKER:
        return FrameHeader(frame[3], frame[4], frame[2], frame[5])
    return None


#: The attribute :func:`message_header` keeps its answer in, with the frame buffer it read.
_HEADER_ATTR = "_coaxgcs_frame_header"


def message_header(msg: Any) -> FrameHeader | None:
    """The header of the frame a received message came in, decoded or not.

    A message of the dialect and an unknown one (pymavlink's ``UNKNOWN_<id>``, whose own
    sender and sequence read 0) both keep their whole frame; a BAD_DATA frame is None: its CRC
    or signature failed, so its header cannot be trusted either.

    Read once per frame: the link's loss counting and the recorder's raw record both ask for
    every frame, so the answer is kept on the message with the buffer it was read from (a
    message packed again, to be re-sent, has a new buffer and is read anew).
    """
    buf = msg.get_msgbuf()
    kept = getattr(msg, _HEADER_ATTR, None)
    if kept is not None and kept[0] is buf:
        return kept[1]
    header = None if msg.get_type() == "BAD_DATA" or not buf else frame_header(buf)
    with contextlib.suppress(AttributeError, TypeError):  # an object that takes no attributes
        setattr(msg, _HEADER_ATTR, (buf, header))
    return header


def ardupilot_mode_name(custom_mode: int, mav_type: int) -> str | None:
    """ArduPilot's name of HEARTBEAT ``custom_mode`` for a vehicle type (None: not in its table)."""
    table = mavutil.mode_mapping_bynumber(mav_type)
    name = table.get(custom_mode) if table else None
    return str(name) if name is not None else None


def ardupilot_mode_number(name: str, mav_type: int) -> int | None:
    """The ``custom_mode`` of an ArduPilot mode name for a vehicle type (None: no such mode)."""
    table = mavutil.mode_mapping_byname(mav_type)
    number = table.get(name.upper()) if table else None
    return int(number) if number is not None else None


def px4_mode_name(custom_mode: int) -> str | None:
    """PX4's name of HEARTBEAT ``custom_mode`` (main mode in bits 16-23, sub mode in 24-31)."""
    name = str(mavutil.interpret_px4_mode(0, custom_mode))
    return None if name == "UNKNOWN" else name


def autopilot_mode_name(autopilot: int, custom_mode: int, mav_type: int) -> str | None:
    """The mode name of HEARTBEAT ``custom_mode`` for ArduPilot or PX4 (HEARTBEAT ``autopilot``);
    None for another autopilot (this project's SITL names its own) or a number not in the table.

    For the link's own event lines, which cannot import the autopilot profiles
    (:mod:`coaxgcs.contract.profiles` builds on this module).
    """
    if autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA:
        return ardupilot_mode_name(custom_mode, mav_type)
    if autopilot == mavlink.MAV_AUTOPILOT_PX4:
        return px4_mode_name(custom_mode)
    return None


def px4_mode_setting(name: str) -> tuple[int, int, int] | None:
    """``(base_mode, main_mode, sub_mode)`` for MAV_CMD_DO_SET_MODE to a PX4 mode name."""
    entry = mavutil.px4_map.get(name.upper())
    return None if entry is None else (int(entry[0]), int(entry[1]), int(entry[2]))


def quaternion_from_euler(roll: float, pitch: float, yaw: float) -> list[float]:
    """``[w, x, y, z]`` of the ZYX (yaw, pitch, roll) Euler angles in rad, as MAVLink's ``q``."""
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    return [
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    ]


def euler_from_quaternion(q: Sequence[float]) -> tuple[float, float, float]:
    """ZYX Euler angles ``(roll, pitch, yaw)`` in rad of ``q = [w, x, y, z]`` (normalized here).

    The one conversion, :func:`controller.quaternion.euler_from_quaternion`, for one quaternion:
    a zero or non-finite one is refused with ValueError (it names no attitude).
    """
    if len(q) == 4:
        roll, pitch, yaw = euler_from_quaternion_array(q).tolist()
        if math.isfinite(roll) and math.isfinite(pitch) and math.isfinite(yaw):
            return roll, pitch, yaw
    raise ValueError(f"quaternion: expected a non-zero finite [w, x, y, z], got {list(q)}")
