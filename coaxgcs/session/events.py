"""What goes into the session state machine (events) and what comes out (actions).

Plain frozen dataclasses, free of pymavlink: the runner decodes MAVLink into events and turns
actions into MAVLink, so the machine is tested with a fake clock and a fake vehicle. Every
event carries ``now_s``, the ground station's monotonic time when it happened.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

#: ``onboard``: the vehicle tracks SET_ATTITUDE_TARGET; ``offboard``: it applies
#: SET_ACTUATOR_CONTROL_TARGET; ``hold``: its safe state, on-board level hold.
VehicleMode = Literal["onboard", "offboard", "hold", "neutral", "unknown"]
Outcome = Literal["completed", "aborted", "preflight_failed"]

# --------------------------------------------------------------------------------------------
# Events (runner -> machine)


@dataclass(frozen=True)
class Tick:
    """Time passes; the runner sends one at least every telemetry period."""

    now_s: float


@dataclass(frozen=True)
class AttitudeSample:
    """One ATTITUDE message: angles and body rates, with both clocks."""

    now_s: float  # ground-station receive time
    vehicle_time_s: float  # the vehicle's time_boot_ms, in s
    angles_rad: FloatArray  # (3,) roll, pitch, yaw
    rates_rad_s: FloatArray  # (3,) p, q, r


@dataclass(frozen=True)
class LinkReport:
    """The link's health: connected (heartbeat fresh), achieved rates by message name."""

    now_s: float
    connected: bool
    rates_hz: Mapping[str, float] = field(default_factory=dict)
    detail: str = ""
    #: The rates were measured after the link's interval requests (:class:`RequestStreams`)
    #: were answered; before that they show what the vehicle sent at its previous rates.
    rates_measured: bool = True


@dataclass(frozen=True)
class VehicleReport:
    """The vehicle's state from its HEARTBEAT."""

    now_s: float
    armed: bool
    mode: VehicleMode


@dataclass(frozen=True)
class CommandResult:
    """A COMMAND_ACK for one of the machine's commands.

    ``command`` is ``"arm"``, ``"disarm"`` or ``"mode:<mode>"`` (the runner knows which mode it
    asked for; an ACK does not say).
    """

    now_s: float
    command: str
    accepted: bool
    detail: str = ""


@dataclass(frozen=True)
class CheckResult:
    """The outcome of a :class:`RunCheck` the runner performed."""

    now_s: float
    name: str
    ok: bool
    detail: str = ""


@dataclass(frozen=True)
class VehicleText:
    """A STATUSTEXT from the vehicle (severity as MAV_SEVERITY, 0 emergency .. 7 debug)."""

    now_s: float
    severity: int
    text: str


@dataclass(frozen=True)
class OperatorAbort:
    """The operator asked to stop (API call, SIGINT, a key in the TUI)."""

    now_s: float
    reason: str = "operator abort"


SessionEvent = (
    Tick
    | AttitudeSample
    | LinkReport
    | VehicleReport
    | CommandResult
    | CheckResult
    | VehicleText
    | OperatorAbort
)

# --------------------------------------------------------------------------------------------
# Actions (machine -> runner)


@dataclass(frozen=True)
class RequestStreams:
    """Ask the vehicle for these message rates (MAV_CMD_SET_MESSAGE_INTERVAL).

    ``again``: ask even if these are the rates already asked for (another ground station
    changed them on the vehicle).
    """

    rates_hz: Mapping[str, float]
    again: bool = False


@dataclass(frozen=True)
class RunCheck:
    """Perform a preflight check that needs I/O and answer with a :class:`CheckResult`.

    Names: ``parameters_verified``, ``loop_timing`` (off-board: the loop's timing under the
    current load against the vehicle's off-board timeout), ``gains_uploaded`` (on-board),
    ``disturbance_set`` (a card with a disturbance request).
    """

    name: str


@dataclass(frozen=True)
class SetMode:
    """Switch the vehicle's mode."""

    mode: VehicleMode


@dataclass(frozen=True)
class Arm:
    """Arm the vehicle (MAV_CMD_COMPONENT_ARM_DISARM 1)."""


@dataclass(frozen=True)
class Disarm:
    """Disarm the vehicle (MAV_CMD_COMPONENT_ARM_DISARM 0)."""


@dataclass(frozen=True)
class SendAttitudeTarget:
    """On-board mode: one SET_ATTITUDE_TARGET with this reference."""

    reference_rad: FloatArray  # (3,)
    run_time_s: float  # seconds since armed


@dataclass(frozen=True)
class ControlCycle:
    """Off-board mode: run the loop on this fresh sample against this reference."""

    sample: AttitudeSample
    reference_rad: FloatArray  # (3,)
    run_time_s: float


@dataclass(frozen=True)
class Mark:
    """Something for the log's event topic: ``kind`` is snake_case (``step_start``, ``abort``)."""

    now_s: float
    kind: str
    text: str
    data: Mapping[str, Any] = field(default_factory=dict)
    severity: int = 6  # MAV_SEVERITY_INFO; warnings and aborts use 4 and 2


@dataclass(frozen=True)
class Finished:
    """The session is over (the last action it emits)."""

    outcome: Outcome
    reason: str


SessionAction = (
    RequestStreams
    | RunCheck
    | SetMode
    | Arm
    | Disarm
    | SendAttitudeTarget
    | ControlCycle
    | Mark
    | Finished
)
