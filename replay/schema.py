"""MCAP topics and their JSON schemas, shared by the recorder (``coaxgcs.recorder``) and the loader.

Pure data, no I/O. Every topic is defined by a JSON schema of ``"type": "object"`` and plain
fields whose names carry their units. The recorder writes most channels as JSON
(``message_encoding = "json"``, ``schema encoding = "jsonschema"``, these schemas); the
high-rate ones (attitude, rates, servo outputs, attitude target, the session's reference and
the off-board cycle) as Protobuf messages made from the same schemas, with their descriptor as
the channel's schema (:mod:`coaxgcs.recorder.protobuf`). Either way a file plots in
Foxglove/Lichtblick and PlotJuggler without plugins. Logs written before are JSON throughout.

Times:

- an MCAP message's ``log_time`` (and ``publish_time``) is the ground station's Unix time in ns
  when the frame was received (or sent);
- ``vehicle_time_s`` is the vehicle's own clock (seconds since its boot, from ``time_boot_ms`` or
  ``time_usec``), present on every topic decoded from a vehicle message. Plots of the vehicle's
  behaviour use it.

Names here are stable: the loader depends on them. Add topics and fields, never rename them.
Other parts of the program (sessions, the off-board loop) register their own topics through the
recorder with the same conventions; :data:`TOPICS` lists only the ones the link records.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

MESSAGE_ENCODING = "json"
SCHEMA_ENCODING = "jsonschema"

#: The MCAP header's ``profile``: empty (no well-known ROS profile applies).
PROFILE = ""
#: The MCAP header's ``library`` prefix; the writer appends its version.
LIBRARY = "coaxgcs"


@dataclass(frozen=True)
class TopicSpec:
    """One MCAP channel: its topic, its schema's name and the JSON schema itself."""

    topic: str
    schema_name: str
    schema: dict[str, Any]
    description: str

    @property
    def fields(self) -> tuple[str, ...]:
        """The schema's property names, in declaration order."""
        return tuple(self.schema.get("properties", {}))


def number(description: str) -> dict[str, Any]:
    """A numeric field (the name carries the unit)."""
    return {"type": "number", "description": description}


def optional_number(description: str) -> dict[str, Any]:
    """A numeric field that is ``null`` while unknown (JSON has no NaN)."""
    return {"type": ["number", "null"], "description": description}


def integer(description: str) -> dict[str, Any]:
    """An integer field (counts, ids, flags as 0/1)."""
    return {"type": "integer", "description": description}


def string(description: str) -> dict[str, Any]:
    """A text field."""
    return {"type": "string", "description": description}


def object_schema(
    title: str, properties: dict[str, dict[str, Any]], required: tuple[str, ...] | None = None
) -> dict[str, Any]:
    """A flat ``"type": "object"`` JSON schema; every property is required unless told."""
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": title,
        "type": "object",
        "properties": properties,
        "required": list(properties if required is None else required),
        "additionalProperties": True,
    }


_VEHICLE_TIME = number("vehicle clock, seconds since its boot")

ATTITUDE = TopicSpec(
    topic="/vehicle/attitude",
    schema_name="coaxgcs.Attitude",
    description="ATTITUDE: Euler angles",
    schema=object_schema(
        "coaxgcs.Attitude",
        {
            "vehicle_time_s": _VEHICLE_TIME,
            "roll_rad": number("roll angle phi"),
            "pitch_rad": number("pitch angle theta"),
            "yaw_rad": number("yaw angle psi"),
        },
    ),
)

RATES = TopicSpec(
    topic="/vehicle/rates",
    schema_name="coaxgcs.BodyRates",
    description="ATTITUDE: body rates",
    schema=object_schema(
        "coaxgcs.BodyRates",
        {
            "vehicle_time_s": _VEHICLE_TIME,
            "p_rad_s": number("roll rate"),
            "q_rad_s": number("pitch rate"),
            "r_rad_s": number("yaw rate"),
        },
    ),
)

#: SERVO_OUTPUT_RAW carries 16 outputs (9..16 are MAVLink 2 extensions, 0 when unused).
SERVO_CHANNELS = 16

SERVO_OUTPUT = TopicSpec(
    topic="/vehicle/servo_output",
    schema_name="coaxgcs.ServoOutput",
    description="SERVO_OUTPUT_RAW: PWM per output, µs (0 = unused)",
    schema=object_schema(
        "coaxgcs.ServoOutput",
        {
            "vehicle_time_s": _VEHICLE_TIME,
            "port": integer("servo output port (bank of 8 outputs)"),
            **{f"servo{i}_us": number(f"output {i} pulse width") for i in range(1, 17)},
        },
    ),
)

ATTITUDE_TARGET = TopicSpec(
    topic="/vehicle/attitude_target",
    schema_name="coaxgcs.AttitudeTarget",
    description="ATTITUDE_TARGET: what the vehicle's controller tracks",
    schema=object_schema(
        "coaxgcs.AttitudeTarget",
        {
            "vehicle_time_s": _VEHICLE_TIME,
            # null where the quaternion names no attitude (zero or not finite; JSON has no NaN)
            "roll_rad": optional_number("target roll, from the normalized quaternion"),
            "pitch_rad": optional_number("target pitch, from the normalized quaternion"),
            "yaw_rad": optional_number("target yaw, from the normalized quaternion"),
            "q_w": optional_number("target quaternion w, as sent"),
            "q_x": optional_number("target quaternion x, as sent"),
            "q_y": optional_number("target quaternion y, as sent"),
            "q_z": optional_number("target quaternion z, as sent"),
            "p_rad_s": number("target roll rate"),
            "q_rad_s": number("target pitch rate"),
            "r_rad_s": number("target yaw rate"),
            "thrust": number("normalized thrust, 0..1"),
            "type_mask": integer("ATTITUDE_TARGET_TYPEMASK bits (ignored fields)"),
        },
    ),
)

HEARTBEAT = TopicSpec(
    topic="/vehicle/heartbeat",
    schema_name="coaxgcs.Heartbeat",
    description="HEARTBEAT of the vehicle: type, mode, armed",
    schema=object_schema(
        "coaxgcs.Heartbeat",
        {
            "system_id": integer("MAVLink system id"),
            "component_id": integer("MAVLink component id"),
            "type": integer("MAV_TYPE"),
            "autopilot": integer("MAV_AUTOPILOT"),
            "base_mode": integer("MAV_MODE_FLAG bits"),
            "custom_mode": integer("autopilot-specific mode"),
            "system_status": integer("MAV_STATE"),
            "armed": integer("1 when MAV_MODE_FLAG_SAFETY_ARMED is set"),
        },
    ),
)

SYS_STATUS = TopicSpec(
    topic="/vehicle/sys_status",
    schema_name="coaxgcs.SysStatus",
    description="SYS_STATUS: battery and the vehicle's own view of the link",
    schema=object_schema(
        "coaxgcs.SysStatus",
        {
            "battery_voltage_V": optional_number("battery voltage (null: unknown)"),
            "battery_current_A": optional_number("battery current (null: unknown)"),
            "battery_remaining_percent": optional_number("remaining charge (null: unknown)"),
            "load_percent": number("processor load"),
            "drop_rate_comm_percent": number("vehicle-side communication drop rate"),
            "errors_comm": integer("vehicle-side communication errors"),
        },
    ),
)

LINK_HEALTH = TopicSpec(
    topic="/link/health",
    schema_name="coaxgcs.LinkHealth",
    description="the ground station's measurement of the link, about 2 Hz",
    schema=object_schema(
        "coaxgcs.LinkHealth",
        {
            "link_up": integer("1 while the vehicle's heartbeat is fresh"),
            "heartbeat_age_s": optional_number("time since the vehicle's last heartbeat"),
            "rx_msgs_per_s": number("frames received per second from the vehicle"),
            "rx_bytes_per_s": number("bytes received per second"),
            "tx_msgs_per_s": number("frames sent per second"),
            "attitude_hz": number("achieved ATTITUDE rate"),
            "servo_output_hz": number("achieved SERVO_OUTPUT_RAW rate"),
            "seq_lost_total": integer("frames missing from the vehicle's sequence numbers"),
            "seq_loss_percent": number("lost / (received + lost), whole session"),
            "bad_crc_total": integer("frames dropped for a bad CRC or unparseable data"),
            "bad_signature_total": integer("frames dropped for a bad or missing signature"),
            "latency_s": optional_number("TIMESYNC round trip (null: no reply yet)"),
            "reconnects_total": integer("times the link came back after being lost"),
            "recorder_drops_total": integer("records the recorder had to drop"),
        },
        required=(
            "link_up",
            "heartbeat_age_s",
            "rx_msgs_per_s",
            "seq_lost_total",
            "bad_crc_total",
            "bad_signature_total",
            "latency_s",
        ),
    ),
)

EVENTS = TopicSpec(
    topic="/events",
    schema_name="coaxgcs.Event",
    description="discrete events: link lost/regained, arm, mode, STATUSTEXT, step start/end, abort",
    schema=object_schema(
        "coaxgcs.Event",
        {
            "kind": string("what happened, a short snake_case word (e.g. link_lost, statustext)"),
            "text": string("human-readable detail"),
            "severity": integer("MAV_SEVERITY (0 emergency .. 7 debug); 6 info for our own"),
        },
        required=("kind", "text"),
    ),
)

PARAM_CHANGES = TopicSpec(
    topic="/params/changes",
    schema_name="coaxgcs.ParamChange",
    description="parameter values as received (PARAM_VALUE), with the previous value when known",
    schema=object_schema(
        "coaxgcs.ParamChange",
        {
            "name": string("parameter id (up to 16 characters)"),
            "value": number("value the vehicle reported"),
            "previous_value": optional_number("value before (null: first seen)"),
            "param_type": integer("MAV_PARAM_TYPE"),
            "param_index": integer("index in the vehicle's list (65535: unknown)"),
            "param_count": integer("number of parameters on the vehicle"),
        },
        required=("name", "value", "previous_value"),
    ),
)

MAVLINK_RAW = TopicSpec(
    topic="/mavlink/raw",
    schema_name="coaxgcs.MavlinkFrame",
    description="every MAVLink frame received and sent, bytes as on the wire (base64)",
    schema=object_schema(
        "coaxgcs.MavlinkFrame",
        {
            "direction": string(
                '"rx" (received), "tx" (sent by the ground station), or "rx_bad" (received '
                "but dropped: bad CRC or signature; msg_id -1, ids and seq 0 when unreadable)"
            ),
            "msg_id": integer("MAVLink message id"),
            "msg_name": string("MAVLink message name"),
            "system_id": integer("sender's system id"),
            "component_id": integer("sender's component id"),
            "seq": integer("sender's sequence number"),
            "frame_b64": {
                "type": "string",
                "contentEncoding": "base64",
                "description": "the whole frame (header, payload, CRC, signature)",
            },
        },
    ),
)

#: Every topic the link records, by topic name.
TOPICS: dict[str, TopicSpec] = {
    spec.topic: spec
    for spec in (
        ATTITUDE,
        RATES,
        SERVO_OUTPUT,
        ATTITUDE_TARGET,
        HEARTBEAT,
        SYS_STATUS,
        LINK_HEALTH,
        EVENTS,
        PARAM_CHANGES,
        MAVLINK_RAW,
    )
}

# --------------------------------------------------------------------------------------------
# Flight-test session topics (written by ``coaxgcs.session``, read by ``replay.mcap_log``)
#
# Not in :data:`TOPICS`: the session registers them with the recorder itself (see
# :data:`SESSION_TOPICS`). For records the ground station makes, ``vehicle_time_s`` is the
# vehicle time estimated from the latest ATTITUDE (its ``time_boot_ms`` plus the time since it
# arrived).

#: Attitude axes and their body rates, in the order of every per-axis field below.
SESSION_AXES = ("roll", "pitch", "yaw")
BODY_RATES = ("p", "q", "r")

#: The card's reference on :data:`SESSION_REFERENCE`: ``roll_rad``, ``pitch_rad``, ``yaw_rad``.
REFERENCE_ANGLE_FIELDS = tuple(f"{ax}_rad" for ax in SESSION_AXES)
#: The reference an off-board cycle answered, on :data:`OFFBOARD_CYCLE`.
CYCLE_REFERENCE_FIELDS = tuple(f"reference_{ax}_rad" for ax in SESSION_AXES)
#: The MPC's predicted next body rate (Figure 9's "expected rate"), on :data:`OFFBOARD_CYCLE`.
CYCLE_EXPECTED_RATE_FIELDS = tuple(f"expected_{r}_rad_s" for r in BODY_RATES)
#: The PWM the off-board command maps to, per servo, on :data:`OFFBOARD_CYCLE`.
CYCLE_EXPECTED_PWM_FIELDS = tuple(f"expected_pwm_{ax}_us" for ax in SESSION_AXES)

SESSION_REFERENCE = TopicSpec(
    topic="/session/reference",
    schema_name="coaxgcs.Reference",
    description=(
        "the card's attitude reference, streamed (on-board) or used by the loop (off-board)"
    ),
    schema=object_schema(
        "coaxgcs.Reference",
        {
            "vehicle_time_s": number("vehicle clock (estimated), seconds since its boot"),
            "run_time_s": number("seconds since the vehicle reported armed"),
            **{
                name: number(f"{ax} reference")
                for ax, name in zip(SESSION_AXES, REFERENCE_ANGLE_FIELDS, strict=True)
            },
        },
    ),
)


def _cycle_properties() -> dict[str, dict[str, Any]]:
    props: dict[str, dict[str, Any]] = {
        "vehicle_time_s": number("vehicle clock of the ATTITUDE sample this cycle answers"),
        "run_time_s": number("seconds since the vehicle reported armed"),
        "sent": integer("1 when the command went out, 0 when it was held back (see reason)"),
        "reason": string("empty when sent; else why not (stale: ..., guard: ...)"),
        "latency_s": number("ATTITUDE received -> command ready"),
        "solve_time_s": number("QP solve time"),
        # Optional (logs written before it have no age): null before the vehicle clock is known.
        "age_s": optional_number("the sample's age on the vehicle clock when the cycle ended"),
        "status": string("solver status, or the fallback's reason"),
        "ok": integer("1 when the MPC solved, 0 when the command is the fallback"),
    }
    for i, (ax, rate) in enumerate(zip(SESSION_AXES, BODY_RATES, strict=True)):
        props[CYCLE_REFERENCE_FIELDS[i]] = number(f"{ax} reference")
        props[f"u_{ax}_Nm"] = optional_number(f"{ax} torque command")
        props[f"control_{ax}_norm"] = optional_number(f"{ax} control sent, u / AF_TLIM, [-1, 1]")
        props[CYCLE_EXPECTED_PWM_FIELDS[i]] = optional_number(
            f"servo {i + 1} PWM the command maps to"
        )
        props[f"d_hat_{ax}_rad_s2"] = optional_number(f"ESO disturbance estimate, {ax}")
        props[f"x_s_{ax}_rad"] = optional_number(f"artificial steady state, {ax}")
        props[f"x_s_{rate}_rad_s"] = optional_number(f"artificial steady state, {rate}")
        props[f"u_s_{ax}_Nm"] = optional_number(f"artificial steady input, {ax}")
        props[f"y_s_{ax}_rad"] = optional_number(f"artificial steady output, {ax}")
        props[CYCLE_EXPECTED_RATE_FIELDS[i]] = optional_number(
            f"the plan's next {rate} (Figure 9's expected rate)"
        )
    return props


OFFBOARD_CYCLE = TopicSpec(
    topic="/offboard/cycle",
    schema_name="coaxgcs.OffboardCycle",
    description="one off-board control cycle: latency, solver, ESO and MPC internals, command",
    schema=object_schema(
        "coaxgcs.OffboardCycle",
        _cycle_properties(),
        tuple(name for name in _cycle_properties() if name != "age_s"),
    ),
)

#: Extra fields of a rate-level loop's cycle on :data:`OFFBOARD_CYCLE` (beyond its schema's
#: own, as ``additionalProperties`` allows; :class:`coaxgcs.session.offboard.CycleRecord`
#: writes them only for a rate-level loop).
CYCLE_RATE_LEVEL_PROPERTIES: dict[str, dict[str, Any]] = {
    "command_level": string('"rate" for a rate-level loop (absent: torque level)'),
    **{
        name: optional_number(what)
        for rate in BODY_RATES
        for name, what in (
            (f"rate_cmd_{rate}_rad_s", f"commanded {rate}, as computed, before the guard"),
            (f"u_s_{rate}_rad_s", f"artificial steady input, {rate}"),
            (f"plan_{rate}_rad_s", f"the plan's next {rate}"),
        )
    },
}

#: The topics a session registers with the recorder.
SESSION_TOPICS = (SESSION_REFERENCE, OFFBOARD_CYCLE)

#: :data:`EVENTS` kinds that mark a step maneuver's start and end.
STEP_START_KIND = "step_start"
STEP_END_KIND = "step_end"
#: Extra fields of a step event (beyond :data:`EVENTS`' own): the loader reads ``axis`` and
#: ``target_rad``; ``to_rad`` is the older name of ``target_rad`` and is still read.
STEP_EVENT_PROPERTIES: dict[str, dict[str, Any]] = {
    "axis": string("the maneuver's axis: roll, pitch or yaw"),
    "target_rad": number("the maneuver's target angle"),
    "from_rad": number("the reference before the maneuver"),
    "vehicle_time_s": number("vehicle clock (estimated) of the mark"),
    "run_time_s": number("seconds since the vehicle reported armed"),
    "index": integer("the maneuver's position in the card"),
    "maneuver": string("the maneuver's kind (step, ramp, doublet, ...)"),
    "start_s": number("the maneuver's start, run time"),
    "end_s": number("the maneuver's end, run time"),
}
STEP_AXIS_FIELD = "axis"
STEP_TARGET_FIELD = "target_rad"
STEP_TARGET_FIELD_OLD = "to_rad"

# --------------------------------------------------------------------------------------------
# Metadata records (MCAP metadata: a name and a str -> str map)

#: Software version, connection, vehicle identity, SITL or real, start time.
META_RECORDING = "coaxgcs.recording"
#: Keys of :data:`META_RECORDING`.
META_RECORDING_KEYS = (
    "software_version",  # coaxgcs version
    "connection",  # the connection string as given
    "vehicle_system_id",
    "vehicle_component_id",
    "vehicle_type",  # MAV_TYPE number
    "vehicle_autopilot",  # MAV_AUTOPILOT number
    "sitl",  # "true" when the peer is coaxgcs's SITL, "false" otherwise, "unknown"
    "started_unix_ns",
    "host",
)
#: The parameter snapshot: parameter name -> value (``repr`` of the float).
META_PARAMS = "coaxgcs.params"
#: Sessions add what they have under their own names, e.g. the card and the controller config.
META_CARD = "coaxgcs.card"
META_CONTROLLER_CONFIG = "coaxgcs.controller_config"
