"""Autopilot profiles: how this project's SITL, ArduPilot and PX4 each want to be flown.

A profile is pure data plus small functions over it (no I/O): the modes a card flies in and
what their HEARTBEAT ``custom_mode`` numbers are called, how the vehicle is armed and how it
says why it refused, the attitude and rate setpoint messages (type mask, what thrust means),
the safe state the ground station puts it in at the end or on an abort, the parameters a
ground station must never write back (read-only or volatile ones the autopilot keeps itself),
the vehicle's own failsafe for a silent off-board link, and the servo output that moves roll
with its neutral PWM.

The profile comes from the vehicle's HEARTBEAT ``autopilot`` field (:func:`profile_for_autopilot`)
unless the user names one (``--autopilot coaxgcs|ardupilot|px4``, :func:`select_profile`).
Mode names come from pymavlink's tables, read through :mod:`coaxgcs.wire.codec`.

Sources: ArduPilot's ``@ReadOnly``/``@Volatile`` parameter tags (AP_Baro, AP_Stats,
AP_InertialSensor, AP_Compass, AP_Mission, ...) and the ``exclude_load`` list pymavlink's
``mavparm`` (MAVProxy's ``param load``) skips; PX4's ``@volatile`` parameters (flight time and
flight counter). ArduPilot's coax and single copters drive roll with the servo whose
``SERVOn_FUNCTION`` is Motor1 (33; Motor3, 35, moves opposite), per ``AP_MotorsCoax``.
"""

from __future__ import annotations

import fnmatch
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from enum import StrEnum
from typing import Literal

from coaxgcs.contract.modes import MODE_NAMES
from coaxgcs.wire.codec import (
    ardupilot_mode_name,
    ardupilot_mode_number,
    mavlink,
    px4_mode_name,
    px4_mode_setting,
)
from controller.rate_model import RateResponse


class Autopilot(StrEnum):
    """The autopilots this tool has a profile for (the ``--autopilot`` choices)."""

    COAXGCS = "coaxgcs"
    ARDUPILOT = "ardupilot"
    PX4 = "px4"


ThrustMeaning = Literal["none", "climb_rate", "normalized_thrust"]

#: SET_ATTITUDE_TARGET type masks (MAVLink ATTITUDE_TARGET_TYPEMASK bits).
RATES_IGNORED = (
    mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
    | mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
    | mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE
)
ATTITUDE_IGNORED = mavlink.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE


@dataclass(frozen=True)
class Setpoint:
    """A setpoint stream: the message, its type mask, and what its thrust field means.

    ``hover_thrust`` is the thrust value that holds altitude (0.5 as a climb rate on ArduPilot:
    neither climb nor sink); None where the vehicle's own parameter says it (PX4's
    ``MPC_THR_HOVER``) or where the message has no thrust.
    """

    message: str
    type_mask: int = 0
    thrust: ThrustMeaning = "none"
    hover_thrust: float | None = None


@dataclass(frozen=True)
class FailsafeParam:
    """The vehicle's own timeout for a silent setpoint stream, as one of its parameters."""

    name: str
    unit_s: float  # seconds per unit of the parameter (0.001 for milliseconds)
    meaning: str

    def timeout_s(self, params: Mapping[str, float]) -> float | None:
        """The timeout in seconds (None: the vehicle lacks the parameter)."""
        value = params.get(self.name)
        return None if value is None else float(value) * self.unit_s


@dataclass(frozen=True)
class RollServo:
    """The servo output (1-based) that moves roll, its neutral PWM and its range (µs)."""

    channel: int
    trim_us: float
    min_us: float | None = None
    max_us: float | None = None


@dataclass(frozen=True)
class AutopilotProfile:
    """One autopilot's side of the contract (module docstring)."""

    autopilot: Autopilot
    #: Modes by role: on-board cards, off-board control, the safe state (see safe_mode).
    onboard_mode: str
    offboard_mode: str
    safe_mode_name: str
    #: A better safe mode where the vehicle has a position estimate (ArduPilot: BRAKE).
    safe_mode_with_position: str | None
    onboard_setpoint: Setpoint
    offboard_setpoint: Setpoint
    #: The setpoint stream must already flow before the switch into the off-board mode (PX4).
    stream_before_mode_switch: bool
    #: The text that starts the vehicle's arming refusals, shown verbatim ("" if none).
    prearm_prefix: str
    #: fnmatch patterns (upper case) of parameters a ground station must never write back.
    param_exclusions: tuple[str, ...]
    failsafe: FailsafeParam
    #: PX4 sends integer parameters bytewise (MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE).
    bytewise_params: bool
    #: How its rate loop follows body-rate setpoints, for the off-board ESO+MPC at rate level
    #: (None: the off-board loop commands torques, as on this SITL).
    rate_response: RateResponse | None = None
    #: How fast the vehicle's clock may fall behind the ground's (s/s) before the off-board
    #: loop counts its samples as delayed (:class:`~coaxgcs.session.vehicle_clock.VehicleClock`).
    vehicle_clock_drift: float = 1e-3

    # ------------------------------------------------------------------ modes

    def mode_name(self, custom_mode: int, mav_type: int = mavlink.MAV_TYPE_COAXIAL) -> str:
        """The name of HEARTBEAT ``custom_mode`` (``custom N`` when the table lacks it)."""
        if self.autopilot is Autopilot.ARDUPILOT:
            name = ardupilot_mode_name(custom_mode, mav_type)
        elif self.autopilot is Autopilot.PX4:
            name = px4_mode_name(custom_mode)
        else:
            name = COAXGCS_MODES.get(custom_mode)
        return name if name is not None else f"custom {custom_mode}"

    def mode_command(
        self, name: str, mav_type: int = mavlink.MAV_TYPE_COAXIAL
    ) -> tuple[float, float, float]:
        """``(param1, param2, param3)`` of MAV_CMD_DO_SET_MODE for mode ``name``.

        :class:`ValueError` naming the mode and the autopilot if it has no such mode.
        """
        custom = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if self.autopilot is Autopilot.PX4:
            setting = px4_mode_setting(name)
            if setting is not None:
                _base, main, sub = setting
                return float(custom), float(main), float(sub)
        else:
            if self.autopilot is Autopilot.ARDUPILOT:
                number = ardupilot_mode_number(name, mav_type)
            else:
                number = {v: k for k, v in COAXGCS_MODES.items()}.get(name.upper())
            if number is not None:
                return float(custom), float(number), 0.0
        raise ValueError(f"mode {name!r}: {self.autopilot} has no such mode")

    def is_mode(
        self, custom_mode: int, name: str, mav_type: int = mavlink.MAV_TYPE_COAXIAL
    ) -> bool:
        """HEARTBEAT ``custom_mode`` is mode ``name``."""
        return self.mode_name(custom_mode, mav_type) == name.upper()

    def safe_mode(self, params: Mapping[str, float], has_position: bool = False) -> str:
        """The mode that makes the vehicle safe at the end of a card or on an abort.

        This SITL: HOLD (level). ArduPilot: BRAKE where a position estimate exists, LAND
        otherwise. PX4: the mode of its own offboard-loss action (``COM_OBL_RC_ACT``), the same
        state a silent link would put it in; LAND when that action is not a mode (terminate,
        disarm) or the parameter is missing.
        """
        if self.autopilot is Autopilot.PX4:
            action = params.get("COM_OBL_RC_ACT")
            mode = PX4_OFFBOARD_LOSS_MODES.get(int(action)) if action is not None else None
            return mode or self.safe_mode_name
        if has_position and self.safe_mode_with_position:
            return self.safe_mode_with_position
        return self.safe_mode_name

    # ------------------------------------------------------------------ arming

    @staticmethod
    def arm_command(arm: bool) -> tuple[int, tuple[float, ...]]:
        """``(command, params)`` of COMMAND_LONG to arm or disarm, the same on every autopilot.

        Never the force value (21196 in param2): a vehicle that refuses says why (its
        :attr:`prearm_prefix` texts), and its checks are never bypassed silently.
        """
        return mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1.0 if arm else 0.0, 0.0)

    def is_prearm_text(self, text: str) -> bool:
        """A STATUSTEXT that gives a reason the vehicle refuses to arm (shown verbatim)."""
        return bool(self.prearm_prefix) and text.startswith(self.prearm_prefix)

    # ------------------------------------------------------------------ parameters

    def excluded(self, name: str) -> bool:
        """``name`` is a parameter a ground station must never write back."""
        upper = name.upper()
        return any(fnmatch.fnmatchcase(upper, pattern) for pattern in self.param_exclusions)

    def split_exclusions(self, names: Iterable[str]) -> tuple[list[str], list[str]]:
        """``(kept, skipped)``: the names to write, and those excluded, each in given order."""
        kept: list[str] = []
        skipped: list[str] = []
        for name in names:
            (skipped if self.excluded(name) else kept).append(name)
        return kept, skipped

    def hover_thrust(self, setpoint: Setpoint, params: Mapping[str, float]) -> float | None:
        """The thrust value of ``setpoint`` that holds altitude on this vehicle.

        A climb-rate thrust: its fixed hover value (0.5 on ArduPilot). A normalized thrust:
        PX4's ``MPC_THR_HOVER``. None where the message carries no thrust or the parameter is
        missing (a card then cannot fly: nothing is guessed).
        """
        if setpoint.hover_thrust is not None:
            return setpoint.hover_thrust
        if setpoint.thrust == "normalized_thrust" and self.autopilot is Autopilot.PX4:
            value = params.get("MPC_THR_HOVER")
            return None if value is None else float(value)
        return None

    def failsafe_problem(self, params: Mapping[str, float], control_period_s: float) -> str | None:
        """Why the vehicle's own off-board failsafe is unfit for this control period (None: fit).

        The timeout must exist and be at least 1.5 control periods (one late command must not
        trip it), and be finite and positive (0 disables it on some autopilots).
        """
        fs = self.failsafe
        timeout = fs.timeout_s(params)
        if timeout is None:
            return f"{fs.name} missing: the vehicle has no {fs.meaning}"
        if not (math.isfinite(timeout) and timeout > 0):
            return f"{fs.name} = {params[fs.name]:g}: expected a positive timeout ({fs.meaning})"
        need = 1.5 * control_period_s
        if timeout < need:
            return (
                f"{fs.name} = {params[fs.name]:g} ({timeout:g} s): expected at least {need:g} s, "
                f"1.5 control periods of {control_period_s:g} s"
            )
        return None

    def roll_servo(self, params: Mapping[str, float]) -> RollServo | None:
        """The servo output that moves roll and its trim, from the vehicle's parameters.

        ArduPilot: the lowest ``n`` with ``SERVOn_FUNCTION`` = 33 (Motor1, the coax/single
        copter's first roll flap), trim ``SERVOn_TRIM``. This SITL: output 1, neutral
        ``PWM_NEUTRAL_1``. PX4's control allocation names no roll servo: None.
        """
        if self.autopilot is Autopilot.ARDUPILOT:
            for n in range(1, 33):
                if params.get(f"SERVO{n}_FUNCTION") == ARDUPILOT_ROLL_SERVO_FUNCTION:
                    return RollServo(
                        n,
                        float(params.get(f"SERVO{n}_TRIM", 1500.0)),
                        _maybe(params.get(f"SERVO{n}_MIN")),
                        _maybe(params.get(f"SERVO{n}_MAX")),
                    )
            return None
        if self.autopilot is Autopilot.COAXGCS:
            neutral = params.get("PWM_NEUTRAL_1")
            if neutral is None:
                return None
            return RollServo(1, float(neutral), _maybe(params.get("PWM_MIN")),
                             _maybe(params.get("PWM_MAX")))  # fmt: skip
        return None


def _maybe(value: float | None) -> float | None:
    return None if value is None else float(value)


#: This project's SITL: the contract's one mode table (README "MAVLink contract").
COAXGCS_MODES: dict[int, str] = MODE_NAMES

#: ArduPilot SERVOn_FUNCTION of the coax/single copter's roll flap (k_motor1).
ARDUPILOT_ROLL_SERVO_FUNCTION = 33

#: PX4 COM_OBL_RC_ACT (offboard loss with RC) -> the mode it switches to.
PX4_OFFBOARD_LOSS_MODES: dict[int, str] = {
    0: "POSCTL",
    1: "ALTCTL",
    2: "MANUAL",
    3: "RTL",
    4: "LAND",
    5: "LOITER",  # "Hold" in QGroundControl: AUTO_LOITER
}

#: pymavlink mavparm's exclude_load (what MAVProxy's ``param load`` skips).
MAVPROXY_EXCLUDE_LOAD = (
    "ARSPD_OFFSET",
    "CMD_INDEX",
    "CMD_TOTAL",
    "FENCE_TOTAL",
    "FORMAT_VERSION",
    "GND_ABS_PRESS",
    "GND_TEMP",
    "LOG_LASTFILE",
    "MIS_TOTAL",
    "SYSID_SW_MREV",
    "SYS_NUM_RESETS",
)

ARDUPILOT_EXCLUSIONS = (
    *MAVPROXY_EXCLUDE_LOAD,
    # @ReadOnly / @Volatile in ArduPilot's parameter tables: written by the autopilot itself.
    "BARO?_GND_PRESS",  # ground pressure, calibrated at every boot
    "BARO_GND_TEMP",
    "BARO_FIELD_ELV",
    "BARO?_DEVID",
    "STAT_*",  # boot count, flight time, run time, reset time
    "INS_ACC*_ID",
    "INS_GYR*_ID",
    "INS?_ACC_ID",
    "INS?_GYR_ID",
    "COMPASS_DEV_ID*",
    "ARSPD*_DEVID",
    "GPS*_CAN_NODEID*",
    "TCAL_TEMP_MIN",
    "TCAL_TEMP_MAX",
    "TCAL_BARO_EXP",
    "VTX_FREQ",
    "RALLY_TOTAL",  # kept by the rally-point protocol, like MIS_TOTAL and FENCE_TOTAL
    # Gyro offsets and their temperature, measured at every boot (INS_GYR_CAL = 1): a pulled
    # file holds an older boot's (seen on the SITL: 0 and -300 written over the fresh ones).
    "INS_GYROFFS_?",
    "INS_GYR?OFFS_?",
    "INS_GYR?_CALTEMP",
)

PX4_EXCLUSIONS = (
    "LND_FLIGHT_T_HI",  # @volatile: total flight time
    "LND_FLIGHT_T_LO",
    "COM_FLIGHT_UUID",  # @volatile: flight counter
    "SYS_AUTOCONFIG",  # 1 resets every parameter at the next boot: never restored from a file
)

COAXGCS = AutopilotProfile(
    autopilot=Autopilot.COAXGCS,
    onboard_mode="ONBOARD_ATTITUDE",
    offboard_mode="OFFBOARD",
    safe_mode_name="HOLD",
    safe_mode_with_position=None,
    onboard_setpoint=Setpoint("SET_ATTITUDE_TARGET", RATES_IGNORED),
    offboard_setpoint=Setpoint("SET_ACTUATOR_CONTROL_TARGET"),  # normalized torques
    stream_before_mode_switch=False,
    prearm_prefix="",
    param_exclusions=(),
    failsafe=FailsafeParam("FS_OFFB_TO_MS", 0.001, "off-board command timeout"),
    bytewise_params=False,
)

#: ArduCopter's coax frame (4.7.0-dev SITL, copter-single + copter-coax defaults) under body-rate
#: setpoints (2026-12-20). ArduPilot's GUIDED integrates the body rates it is sent into its own
#: attitude target, shapes them (ATC_INPUT_TC) and closes its angle loop on that target
#: (AC_AttitudeControl::input_rate_bf_roll_pitch_yaw_rads): the angle follows the integral of
#: the commands, later. Roll and pitch: 0.07/0.08 s and 20 ms from an off-board flight's small
#: commands, 0.12-0.14 s and 30-50 ms from 1 rad/s pulses (the shaping limits the
#: acceleration); the model takes 0.10/0.11 s and 30 ms (one period at 20 Hz; 20 ms rounded to
#: none). Yaw: 0.2 s and 0.15 s, bounded to 0.3 rad/s. Held yaw-rate steps of 0.1-0.3 rad/s fit
#: 0.07 s / 0.1 s, but with that model the ground loop limit-cycled (+-4 deg, 1.2 s period,
#: bang-bang +-0.3 rad/s commands, the disturbance estimate swinging +-5 rad/s^2); an
#: ArduPilot-like plant (target integration, shaping 0.15 s, yaw-rate lag 0.2 s) reproduces
#: that cycle, and 0.2 s / 0.15 s is the model that stays within 0.4 deg on plants with a yaw
#: lag of 0.05-0.3 s. The earlier 0.5 s / 0.1 s with a 0.5 rad/s bound was a saturated fit: at
#: 0.5 rad/s the yaw output reaches 0.8-0.9 of its range and ArduPilot's target runs ahead of
#: the vehicle (a +-10 deg limit cycle, and Problem (10) infeasible for |d| > 1 rad/s^2).
ARDUPILOT_COAX_RATE_RESPONSE = RateResponse(
    time_constant_s=(0.10, 0.11, 0.20), delay_s=(0.03, 0.03, 0.15), rate_limit_rad_s=(3.0, 3.0, 0.3)
)

ARDUPILOT = AutopilotProfile(
    autopilot=Autopilot.ARDUPILOT,
    onboard_mode="GUIDED_NOGPS",
    offboard_mode="GUIDED_NOGPS",
    safe_mode_name="LAND",
    safe_mode_with_position="BRAKE",
    # Thrust is a climb rate (0.5: hold altitude) unless GUID_OPTIONS bit 3 says thrust.
    onboard_setpoint=Setpoint("SET_ATTITUDE_TARGET", RATES_IGNORED, "climb_rate", 0.5),
    offboard_setpoint=Setpoint("SET_ATTITUDE_TARGET", ATTITUDE_IGNORED, "climb_rate", 0.5),
    stream_before_mode_switch=False,
    prearm_prefix="PreArm:",
    param_exclusions=ARDUPILOT_EXCLUSIONS,
    failsafe=FailsafeParam(
        "GUID_TIMEOUT", 1.0, "guided-mode setpoint timeout (attitude held level on expiry)"
    ),
    bytewise_params=False,
    rate_response=ARDUPILOT_COAX_RATE_RESPONSE,
    # ArduPilot's SITL loses time when the machine is loaded and never makes it up (its
    # Aircraft::sync_frame_time caps the sleep debt at 100 ms): its clock fell 55 to 273 ms
    # behind ours within seconds at load 12, and with 1e-3 every sample after that looked
    # 55-273 ms old, so the loop sent nothing. Up to 10 % slow is allowed; a stall of ours
    # (samples arriving late at once) still shows its whole length.
    vehicle_clock_drift=0.1,
)

PX4 = AutopilotProfile(
    autopilot=Autopilot.PX4,
    onboard_mode="OFFBOARD",
    offboard_mode="OFFBOARD",
    safe_mode_name="LAND",
    safe_mode_with_position=None,
    onboard_setpoint=Setpoint("SET_ATTITUDE_TARGET", RATES_IGNORED, "normalized_thrust"),
    offboard_setpoint=Setpoint("SET_ATTITUDE_TARGET", ATTITUDE_IGNORED, "normalized_thrust"),
    stream_before_mode_switch=True,  # PX4 refuses OFFBOARD without a setpoint stream (> 2 Hz)
    prearm_prefix="Preflight Fail:",
    param_exclusions=PX4_EXCLUSIONS,
    failsafe=FailsafeParam("COM_OF_LOSS_T", 1.0, "offboard-loss timeout"),
    bytewise_params=True,
    rate_response=RateResponse(),
)

PROFILES: dict[Autopilot, AutopilotProfile] = {
    Autopilot.COAXGCS: COAXGCS,
    Autopilot.ARDUPILOT: ARDUPILOT,
    Autopilot.PX4: PX4,
}

#: ArduPilot SET_ATTITUDE_TARGET thrust is a thrust, not a climb rate, with this GUID_OPTIONS bit.
ARDUPILOT_GUID_OPTIONS_THRUST_BIT = 3


def profile_for_autopilot(autopilot: int) -> AutopilotProfile:
    """The profile of HEARTBEAT ``autopilot`` (MAV_AUTOPILOT): ArduPilot, PX4, else this SITL."""
    if autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA:
        return ARDUPILOT
    if autopilot == mavlink.MAV_AUTOPILOT_PX4:
        return PX4
    return COAXGCS


def profile_named(name: str) -> AutopilotProfile:
    """The profile called ``name``; :class:`ValueError` lists the choices."""
    try:
        return PROFILES[Autopilot(name.strip().lower())]
    except ValueError:
        choices = "|".join(a.value for a in Autopilot)
        raise ValueError(f"--autopilot {name!r}: expected {choices}") from None


def select_profile(autopilot: int | None, override: str | None = None) -> AutopilotProfile:
    """The user's choice if given, else the heartbeat's (this SITL when none was heard)."""
    if override:
        return profile_named(override)
    return profile_for_autopilot(autopilot if autopilot is not None else -1)


def ardupilot_thrust_is_climb_rate(params: Mapping[str, float]) -> bool:
    """ArduPilot reads SET_ATTITUDE_TARGET's thrust as a climb rate (GUID_OPTIONS bit 3 clear)."""
    options = int(params.get("GUID_OPTIONS", 0))
    return not options & (1 << ARDUPILOT_GUID_OPTIONS_THRUST_BIT)
