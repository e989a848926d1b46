"""What the session's words mean on each autopilot: the runner's vehicle adapter.

The session machine (:mod:`coaxgcs.session.machine`) speaks this project's contract: modes
``onboard``/``offboard``/``hold``, "armed" as the moment the card's clock starts, a level
attitude reference without thrust. A :class:`VehicleAdapter` turns that into the vehicle's own
messages and the vehicle's reports back into the session's events, from the autopilot profile
(:mod:`coaxgcs.contract.profiles`):

- :class:`ContractVehicle`: this project's SITL, exactly as the runner always flew it.
- :class:`ArduPilotVehicle`: ``onboard`` and ``offboard`` are both GUIDED_NOGPS (the vehicle's
  mode is reported as the card's), ``hold`` (the safe state) is LAND; SET_ATTITUDE_TARGET
  carries thrust as a climb rate (0.5 holds altitude): the attitude for on-board cards, body
  rates with the attitude ignored for the off-board loop at rate level (:meth:`rate_target`).
  "Armed" for the session means *ready*: armed, then climbed to the card's take-off altitude
  (judged from GLOBAL_POSITION_INT.relative_alt) while this adapter streams a level attitude
  with a climb thrust; only then does the card's clock start. A refused arm names the vehicle's
  PreArm texts verbatim; a disarm before ready is a refusal. LAND ends in the vehicle's own
  disarm after touchdown, which the session's safing waits for (a MAVLink disarm in the air is
  refused by ArduCopter, so re-sending it is harmless).

Sans-IO apart from building MAVLink messages (through :mod:`coaxgcs.wire.codec`): the runner
sends what :meth:`VehicleAdapter.tick` returns and feeds what :meth:`VehicleAdapter.filter`
returns.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterable, Mapping
from typing import Any, ClassVar

from coaxgcs.contract.modes import MODE_HOLD, MODE_NEUTRAL, MODE_OFFBOARD, MODE_ONBOARD_ATTITUDE
from coaxgcs.contract.profiles import ARDUPILOT, AutopilotProfile
from coaxgcs.session.events import (
    CommandResult,
    SessionEvent,
    VehicleMode,
    VehicleReport,
    VehicleText,
)
from coaxgcs.wire.codec import mavlink, quaternion_from_euler

#: The identity quaternion (w, x, y, z) sent where the attitude is ignored: ArduCopter zeroes
#: it then (rate control); a unit quaternion keeps the message valid for any reader.
IDENTITY_QUATERNION = (1.0, 0.0, 0.0, 0.0)

#: The contract's custom_mode values (README, "MAVLink contract") by session mode name.
MODE_IDS: dict[str, int] = {
    "neutral": MODE_NEUTRAL,
    "onboard": MODE_ONBOARD_ATTITUDE,
    "offboard": MODE_OFFBOARD,
    "hold": MODE_HOLD,
}
CONTRACT_MODE_NAMES: dict[int, VehicleMode] = {v: k for k, v in MODE_IDS.items()}  # type: ignore[misc]

#: Body rates (bits 0-2) and throttle (bit 6) ignored: an attitude-only setpoint.
IGNORE_RATES_AND_THRUST = 0b0100_0111
#: Default take-off altitude (m) when a card names none.
DEFAULT_TAKEOFF_ALTITUDE_M = 2.0
#: ArduPilot climb-rate thrust while taking off (0.5 holds; 1.0 is the full WPNAV_SPEED_UP).
TAKEOFF_CLIMB_THRUST = 0.75
#: The take-off is over at this share of the take-off altitude.
TAKEOFF_REACHED_SHARE = 0.9
#: Rate of GLOBAL_POSITION_INT asked for the take-off (Hz).
ALTITUDE_STREAM_HZ = 10.0


class VehicleAdapter:
    """This project's SITL (the contract); subclasses override for other autopilots."""

    profile_name = "coaxgcs"
    #: The vehicle's name of the session's "hold" (the safe state), for summaries.
    safe_mode_name = "HOLD"
    #: Extra telemetry the adapter needs, asked with the session's streams (name -> Hz).
    extra_streams: ClassVar[Mapping[str, float]] = {}

    def mode_name(self, custom_mode: int) -> VehicleMode:
        """The session's name of HEARTBEAT ``custom_mode``."""
        return CONTRACT_MODE_NAMES.get(int(custom_mode), "unknown")

    def mode_params(self, mode: str) -> tuple[float, float, float]:
        """MAV_CMD_DO_SET_MODE ``(param1, param2, param3)`` for the session's ``mode``."""
        return float(mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(MODE_IDS[mode]), 0.0

    def observe(self, msg: Any, now_s: float) -> None:
        """Every message heard from the vehicle (before :meth:`filter`)."""

    def filter(self, event: SessionEvent) -> list[SessionEvent]:
        """The session events for one event the runner built from the vehicle's message."""
        return [event]

    def attitude_target(
        self, boot_ms: int, system: int, component: int, reference_rad: Iterable[float]
    ) -> Any:
        """The SET_ATTITUDE_TARGET for the session's attitude reference."""
        ref = [float(v) for v in reference_rad]
        return mavlink.MAVLink_set_attitude_target_message(
            boot_ms, system, component, IGNORE_RATES_AND_THRUST,
            quaternion_from_euler(*ref), 0.0, 0.0, 0.0, 0.0,
        )  # fmt: skip

    def rate_target(
        self, boot_ms: int, system: int, component: int, rates_rad_s: Iterable[float]
    ) -> Any:
        """The body-rate setpoint for the off-board loop at rate level; this SITL takes torques
        (SET_ACTUATOR_CONTROL_TARGET), so :class:`ValueError`."""
        raise ValueError(f"{self.profile_name}: the off-board loop commands torques, not rates")

    def fly_card(self, card_mode: str) -> None:
        """The card about to fly is ``card_mode`` (``onboard``/``offboard``): the session's
        words for the vehicle's modes may depend on it."""

    def tick(self, now_s: float, boot_ms: int, system: int, component: int) -> list[Any]:
        """Messages the adapter itself sends now (ArduPilot's take-off setpoints)."""
        return []

    def status(self) -> str:
        """A short status for the runner's status line ("" when nothing to say)."""
        return ""


ContractVehicle = VehicleAdapter


class ArduPilotVehicle(VehicleAdapter):
    """ArduCopter in GUIDED_NOGPS, LAND as the safe state; see the module docstring."""

    profile_name = "ardupilot"
    extra_streams: ClassVar[Mapping[str, float]] = {"GLOBAL_POSITION_INT": ALTITUDE_STREAM_HZ}

    def __init__(
        self,
        takeoff_altitude_m: float = DEFAULT_TAKEOFF_ALTITUDE_M,
        reference_period_s: float = 0.02,
        mav_type: int = mavlink.MAV_TYPE_COAXIAL,
        profile: AutopilotProfile = ARDUPILOT,
    ) -> None:
        if not (math.isfinite(takeoff_altitude_m) and takeoff_altitude_m > 0):
            raise ValueError(f"takeoff_altitude_m: expected > 0, got {takeoff_altitude_m}")
        self.profile = profile
        self.safe_mode_name = profile.safe_mode_name
        self.mav_type = mav_type
        self.takeoff_altitude_m = takeoff_altitude_m
        self.reference_period_s = reference_period_s
        self.altitude_m: float | None = None
        self.armed = False
        self.ready = False  # armed and at the take-off altitude: the session's "armed"
        self._mode_names: dict[str, VehicleMode] = {
            profile.onboard_mode: "onboard",
            profile.safe_mode_name: "hold",
        }
        self._prearm: deque[str] = deque(maxlen=8)
        self._next_send_s = -math.inf
        self._arm_asked = False

    # ------------------------------------------------------------------ modes

    def mode_name(self, custom_mode: int) -> VehicleMode:
        name = self.profile.mode_name(int(custom_mode), self.mav_type)
        return self._mode_names.get(name, "unknown")

    def fly_card(self, card_mode: str) -> None:
        # On- and off-board cards both fly in GUIDED_NOGPS: it is the card's mode, so that the
        # session sees the vehicle stay in it (and leave it, for LAND or a failsafe).
        if card_mode not in ("onboard", "offboard"):
            raise ValueError(f"card mode {card_mode!r}: expected onboard or offboard")
        for name in {self.profile.onboard_mode, self.profile.offboard_mode}:
            self._mode_names[name] = card_mode  # type: ignore[assignment]

    def mode_params(self, mode: str) -> tuple[float, float, float]:
        name = {"onboard": self.profile.onboard_mode, "offboard": self.profile.offboard_mode,
                "hold": self.profile.safe_mode_name}.get(mode)  # fmt: skip
        if name is None:
            raise ValueError(f"mode {mode!r}: no ArduPilot mode for it")
        return self.profile.mode_command(name, self.mav_type)

    # ------------------------------------------------------------------ reports

    def observe(self, msg: Any, now_s: float) -> None:
        kind = msg.get_type()
        if kind == "GLOBAL_POSITION_INT":
            self.altitude_m = float(msg.relative_alt) / 1000.0
        elif kind == "STATUSTEXT":
            text = msg.text.decode(errors="replace") if isinstance(msg.text, bytes) else msg.text
            text = str(text).rstrip("\x00")
            if self.profile.is_prearm_text(text) or text.startswith("Arm:"):
                self._prearm.append(text)

    def filter(self, event: SessionEvent) -> list[SessionEvent]:
        if isinstance(event, CommandResult) and event.command == "arm":
            self._arm_asked = True
            if event.accepted:
                return []  # the session's clock starts when ready, not at the ack
            texts = "; ".join(dict.fromkeys(self._prearm))
            detail = event.detail + (f" ({texts})" if texts else "")
            return [CommandResult(event.now_s, "arm", False, detail)]
        if isinstance(event, VehicleReport):
            was_armed, self.armed = self.armed, event.armed
            if self.ready:
                return [event]
            if was_armed and not event.armed:
                alt = "unknown" if self.altitude_m is None else f"{self.altitude_m:.2f} m"
                why = f"the vehicle disarmed during take-off (altitude {alt})"
                return [CommandResult(event.now_s, "arm", False, why)]
            if event.armed and self._at_altitude():
                self.ready = True
                return [event]
            # Not ready yet: the session still waits for "armed".
            return [VehicleReport(event.now_s, False, event.mode)]
        if isinstance(event, VehicleText):
            return [event]
        return [event]

    def _at_altitude(self) -> bool:
        alt = self.altitude_m
        return alt is not None and alt >= TAKEOFF_REACHED_SHARE * self.takeoff_altitude_m

    # ------------------------------------------------------------------ setpoints

    def attitude_target(
        self, boot_ms: int, system: int, component: int, reference_rad: Iterable[float]
    ) -> Any:
        ref = [float(v) for v in reference_rad]
        setpoint = self.profile.onboard_setpoint
        thrust = setpoint.hover_thrust if setpoint.hover_thrust is not None else 0.5
        return mavlink.MAVLink_set_attitude_target_message(
            boot_ms, system, component, setpoint.type_mask,
            quaternion_from_euler(*ref), 0.0, 0.0, 0.0, float(thrust),
        )  # fmt: skip

    def rate_target(
        self, boot_ms: int, system: int, component: int, rates_rad_s: Iterable[float]
    ) -> Any:
        """SET_ATTITUDE_TARGET with the attitude ignored: body rates ``rates_rad_s`` (p, q, r)
        and the hover thrust (a climb rate of 0 at 0.5), per ArduCopter's
        ``handle_message_set_attitude_target``: the thrust must not be ignored (bit 6 clear:
        the message is dropped and the vehicle re-initialised otherwise), the three rates are
        given together (bits 0-2 clear: one ignored alone is "ill-defined" and dropped), and
        ATTITUDE_IGNORE (bit 7) zeroes the quaternion, which makes ``ModeGuided`` follow the
        rates (``input_rate_bf_roll_pitch_yaw_rads``). :class:`ValueError` for rates that are
        not three finite numbers within the profile's rate limits: never sent."""
        rates = [float(v) for v in rates_rad_s]
        response = self.profile.rate_response
        if response is None:
            raise ValueError(f"{self.profile.autopilot}: no rate-level setpoint in its profile")
        if len(rates) != 3 or not all(math.isfinite(r) for r in rates):
            raise ValueError(f"body rates {rates}: expected 3 finite numbers (rad/s)")
        for axis, rate, limit in zip("pqr", rates, response.rate_limit_rad_s, strict=True):
            if abs(rate) > limit:
                raise ValueError(f"body rate {axis} = {rate:g} rad/s: beyond its limit ±{limit:g}")
        setpoint = self.profile.offboard_setpoint
        thrust = setpoint.hover_thrust if setpoint.hover_thrust is not None else 0.5
        return mavlink.MAVLink_set_attitude_target_message(
            boot_ms & 0xFFFFFFFF, system, component, setpoint.type_mask,
            IDENTITY_QUATERNION, rates[0], rates[1], rates[2], float(thrust),
        )  # fmt: skip

    def tick(self, now_s: float, boot_ms: int, system: int, component: int) -> list[Any]:
        if not self.armed or self.ready or now_s < self._next_send_s:
            return []
        self._next_send_s = now_s + self.reference_period_s
        setpoint = self.profile.onboard_setpoint
        return [
            mavlink.MAVLink_set_attitude_target_message(
                boot_ms, system, component, setpoint.type_mask,
                quaternion_from_euler(0.0, 0.0, 0.0), 0.0, 0.0, 0.0, TAKEOFF_CLIMB_THRUST,
            )
        ]  # fmt: skip

    def status(self) -> str:
        if self.ready or not self.armed:
            return ""
        alt = "?" if self.altitude_m is None else f"{self.altitude_m:.2f}"
        return f"take-off {alt}/{self.takeoff_altitude_m:g} m"


def vehicle_adapter(
    profile: AutopilotProfile,
    *,
    takeoff_altitude_m: float = DEFAULT_TAKEOFF_ALTITUDE_M,
    reference_period_s: float = 0.02,
    mav_type: int = mavlink.MAV_TYPE_COAXIAL,
) -> VehicleAdapter:
    """The adapter for ``profile``'s autopilot (this SITL's contract for any other: PX4's cards
    are refused in preflight, its vehicle lacking the contract's parameters)."""
    if profile.autopilot.value == "ardupilot":
        return ArduPilotVehicle(takeoff_altitude_m, reference_period_s, mav_type, profile)
    return VehicleAdapter()
