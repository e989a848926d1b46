"""Quaternion to Euler angles, the project's one conversion (pure numerics).

MAVLink carries attitude targets as a quaternion ``q = [w, x, y, z]`` (ATTITUDE_TARGET,
SET_ATTITUDE_TARGET) and PX4 logs attitude the same way; everything downstream works in
roll, pitch, yaw (ZYX order, rad). The ground station's codec, the recorder and the foreign-log
readers all convert through :func:`euler_from_quaternion`. It lives here, in the package that
imports nothing, because ``replay`` may not import ``coaxgcs``.

The quaternion is normalized first: a sender's float32 rounding (or a log's) leaves ``|q|``
slightly off 1, and without normalizing, ``asin`` of the pitch term is fed a value a little
outside ``[-1, 1]`` near ±90° and roll/yaw are scaled wrongly for any ``|q| != 1``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import numpy.typing as npt

__all__ = ["euler_from_quaternion"]


def euler_from_quaternion(q: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """ZYX Euler angles ``(roll, pitch, yaw)`` in rad of ``q = [w, x, y, z]``, normalized first.

    ``q`` is one quaternion (shape ``(4,)``, result ``(3,)``) or many (shape ``(n, 4)``, result
    ``(n, 3)``). A quaternion with a zero, NaN or infinite norm has no attitude: its row is NaN
    (a gap in a log; a caller refusing one command checks with ``np.isfinite``).
    """
    a = np.asarray(q, dtype=np.float64)
    if a.shape[-1:] != (4,) or a.ndim > 2:
        raise ValueError(f"quaternion: expected shape (4,) or (n, 4) [w, x, y, z], got {a.shape}")
    if a.ndim == 1:
        # One quaternion (the SITL converts every command): math on floats, 20x cheaper than
        # numpy's per-call overhead on four numbers; the same formula, :func:`_zyx`.
        w, x, y, z = a.tolist()
        n = math.sqrt(w * w + x * x + y * y + z * z)
        if not (n > 0.0 and math.isfinite(n)):
            return np.full(3, np.nan)
        return np.array(_zyx(w / n, x / n, y / n, z / n, math.atan2, math.asin, _clip_float))
    # A zero or non-finite norm leaves its row NaN through ``where`` (no division warning).
    norm = np.sqrt(np.einsum("...i,...i->...", a, a))[..., None]
    valid = np.isfinite(norm) & (norm > 0.0)
    u = np.divide(a, norm, out=np.full_like(a, np.nan), where=valid)
    roll, pitch, yaw = _zyx(u[:, 0], u[:, 1], u[:, 2], u[:, 3], np.arctan2, np.arcsin, _clip_array)
    return np.column_stack([roll, pitch, yaw])


def _clip_float(v: float) -> float:
    return -1.0 if v < -1.0 else min(v, 1.0)


def _clip_array(v: Any) -> Any:
    return np.clip(v, -1.0, 1.0)


def _zyx(w: Any, x: Any, y: Any, z: Any, atan2: Any, asin: Any, clip: Any) -> tuple[Any, Any, Any]:
    """Roll, pitch, yaw of a unit quaternion's components (floats with ``math``, arrays with
    numpy: the one formula). The pitch term is clipped: rounding may push it just past ±1.
    """
    roll = atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = asin(clip(2.0 * (w * y - z * x)))
    yaw = atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw
