"""Values that cross the boundary between the controllers and whoever drives them.

The simulator, the SITL's on-board controller and the ground station's off-board loop all drive
an :class:`AttitudeController` the same way: once per sample, a :class:`Measurement` and a
reference in, a :class:`ControlOutput` out.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Measurement:
    """What the vehicle measures at one sample: Euler angles and body rates.

    A controller uses the rates only where its configuration says they are measured.
    """

    angles_rad: FloatArray  # (3,) phi, theta, psi
    rates_rad_s: FloatArray  # (3,) p, q, r


@dataclass(frozen=True)
class ControlOutput:
    """One controller step's result.

    ``u_Nm`` is always finite and within the controller's input bounds: where the solver did not
    return a solution, ``ok`` is False, ``status`` says why and ``u_Nm`` is the controller's
    documented fallback.
    """

    u_Nm: FloatArray  # (3,) the torque to apply now
    ok: bool  # False when u_Nm came from a fallback
    status: str  # "solved" or the reason for the fallback
    solve_time_s: float = 0.0  # time spent in the QP solver (0 for non-MPC controllers)
    x_hat: FloatArray | None = None  # (6,) state the controller used as x_t
    d_hat: FloatArray | None = None  # (3,) disturbance estimate, rad/s²
    x_s: FloatArray | None = None  # (6,) artificial steady state
    u_s: FloatArray | None = None  # (3,) its input, N·m
    y_s: FloatArray | None = None  # (3,) its output, rad
    x_pred: FloatArray | None = None  # (6,) the plan's next state (Figure 9's "expected rate")


class AttitudeController(Protocol):
    """A discrete attitude controller run once per ``sample_time_s``."""

    name: str
    sample_time_s: float

    def reset(self, x0: FloatArray) -> None:
        """Start again from the state ``x0`` (6,), with zero disturbance estimate."""
        ...

    def step(self, measurement: Measurement, reference_rad: FloatArray) -> ControlOutput:
        """One sample: the measurement at this instant and the angle reference (3,) in rad."""
        ...
