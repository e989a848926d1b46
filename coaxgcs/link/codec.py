"""The ground station's one door to pymavlink.

pymavlink chooses MAVLink 1 or 2 and the dialect from the environment at its first import, and
receiving a MAVLink 2 frame otherwise flips process-global state; :mod:`replay.mavlink` fixes
that environment before importing it (one set-up shared with the foreign-log readers), and every
ground-station module takes ``mavlink`` and ``mavutil`` from here.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from replay.mavlink import mavlink, mavutil

__all__ = ["euler_from_quaternion", "mavlink", "mavutil", "quaternion_from_euler"]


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
    """ZYX Euler angles ``(roll, pitch, yaw)`` in rad of ``q = [w, x, y, z]`` (normalized here)."""
    w, x, y, z = (float(v) for v in q)
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if not (n > 0 and math.isfinite(n)):
        raise ValueError(f"quaternion: expected a non-zero finite [w, x, y, z], got {list(q)}")
    w, x, y, z = w / n, x / n, y / n, z / n
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw
