"""Angles wrapped to one turn (pure numerics).

MAVLink reports roll and yaw in [-pi, pi]: an angle, a difference of two angles or a heading
added to a card's yaw is brought back there, or compared the short way round, with these.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

__all__ = ["wrap_pi", "wrap_pi_array"]


def wrap_pi(angle_rad: float) -> float:
    """``angle_rad`` wrapped to [-pi, pi]; NaN and ±inf are returned as they are."""
    return math.remainder(angle_rad, math.tau) if math.isfinite(angle_rad) else angle_rad


def wrap_pi_array(angles_rad: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Each of ``angles_rad`` wrapped to [-pi, pi) (NaN stays NaN)."""
    a = np.asarray(angles_rad, dtype=np.float64)
    out: npt.NDArray[np.float64] = np.remainder(a + math.pi, math.tau) - math.pi
    return out
