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
    norm = np.sqrt(np.sum(a * a, axis=-1, keepdims=True))
    valid = np.isfinite(norm) & (norm > 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        u = np.where(valid, a / np.where(valid, norm, 1.0), np.nan)
    w, x, y, z = u[..., 0], u[..., 1], u[..., 2], u[..., 3]
    roll = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return np.stack([roll, pitch, yaw], axis=-1)
