"""Flight modes of this project's vehicle (the SITL), as HEARTBEAT ``custom_mode`` values
(README, "MAVLink contract"): the table both the SITL and the ground station use."""

from __future__ import annotations

#: Armed: zero torque, servos at neutral; the airframe is free (disturbances act).
MODE_NEUTRAL = 0
#: Armed: the on-board ESO+MPC tracks the SET_ATTITUDE_TARGET reference (level at first).
MODE_ONBOARD_ATTITUDE = 1
#: Armed: SET_ACTUATOR_CONTROL_TARGET torques go to the servos; the failsafe watches them.
MODE_OFFBOARD = 2
#: Armed: the on-board controller holds level attitude (entered by the off-board failsafe).
MODE_HOLD = 3

MODE_NAMES: dict[int, str] = {
    MODE_NEUTRAL: "NEUTRAL",
    MODE_ONBOARD_ATTITUDE: "ONBOARD_ATTITUDE",
    MODE_OFFBOARD: "OFFBOARD",
    MODE_HOLD: "HOLD",
}

#: Modes in which the on-board controller runs.
CONTROLLED_MODES = (MODE_ONBOARD_ATTITUDE, MODE_HOLD)

#: MAV_CMD_COMPONENT_ARM_DISARM param2 that skips the pre-arm checks (MAVLink convention).
FORCE_ARM_MAGIC = 21196
