"""What the vehicle's command and parameter handlers may touch (:class:`VehicleCore`), and the
counters it keeps.

:mod:`.commands` and :mod:`.param_effects` act on a vehicle through this protocol, not through
:class:`coaxgcs.sitl.vehicle.Vehicle` and its private members, so the vehicle imports them and
they do not import it (no import cycle); ``Vehicle`` satisfies the protocol structurally.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

from coaxgcs.sitl import telemetry as tm
from coaxgcs.sitl.config import SitlSetup
from coaxgcs.sitl.disturbance import DisturbanceModel
from coaxgcs.sitl.onboard import OnboardController
from coaxgcs.sitl.params import ParamTable
from coaxgcs.sitl.plant import OutputMapping, Plant, Sensor


@dataclass
class Counters:
    """What the vehicle counted; SYS_STATUS carries most of them (README contract)."""

    messages_received: int = 0
    bad_frames: int = 0  # garbage, truncated frames, bad CRC
    signing_rejected: int = 0  # unsigned or badly signed frames while a key is set
    unknown_messages: int = 0  # ids not in the dialect
    wrong_target: int = 0  # commands for another system or component
    invalid_commands: int = 0  # NaN / inf / out-of-range command fields, bad quaternions
    handler_faults: int = 0  # a handler raised on a message (a bug, but never fatal)
    offboard_failsafes: int = 0  # timeouts and invalid off-board commands
    controller_fallbacks: int = 0  # on-board steps whose QP was not solved
    params_refused: int = 0
    controller_rebuilds: int = 0
    crashes: int = 0  # the airframe tumbled: disarmed by the simulation


class VehicleCore(Protocol):
    """The state and operations of the simulated vehicle its handlers use."""

    setup: SitlSetup
    sysid: int
    rate_hz: int
    tick: int
    tick_us: float
    counters: Counters
    params: ParamTable
    params_file: Path | None
    onboard: OnboardController
    plant: Plant
    sensor: Sensor
    output: OutputMapping
    armed: bool
    mode: int
    arm_tick: int
    command_Nm: tuple[float, float, float]
    reference_rad: tuple[float, float, float]
    last_offboard_tick: int | None
    streams: dict[int, tm.Stream]

    def send(self, msg: Any) -> None:
        """Queue a message to the ground station."""
        ...

    def text(self, severity: int, text: str) -> None:
        """Queue a STATUSTEXT (chunked when long)."""
        ...

    def refuse_bad_input(self, text: str) -> None:
        """Count a refusal for NaN / out-of-range fields and say why (rate-limited)."""
        ...

    def measurement(self) -> tuple[float, float, float, float, float, float]:
        """What the sensors read now."""
        ...

    def set_command(self, torque_Nm: tuple[float, float, float]) -> None:
        """Command these torques (through the output mapping)."""
        ...

    def start_controller(self) -> None:
        """Reset the on-board controller from the measured state; it steps from now."""
        ...

    def controller_values(self) -> dict[str, float]:
        """The staged controller parameters."""
        ...

    def output_mapping(self, values: dict[str, float]) -> OutputMapping:
        """The torque-to-PWM mapping these parameter values make."""
        ...

    def new_disturbance(self) -> DisturbanceModel:
        """A disturbance model from the DIST_* parameters (freshly seeded)."""
        ...

    def delay_steps(self) -> int:
        """The sensor delay in physics steps."""
        ...

    def stream_message(self, mid: int) -> Any:
        """The current message of stream ``mid``."""
        ...
