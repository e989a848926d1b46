"""The vehicle side of the MAVLink contract, sans-IO.

:class:`Vehicle` owns the simulated airframe (:mod:`.plant`), the on-board controller and the
parameter table. It is driven by two calls, both at the vehicle's own simulated time:

- :meth:`Vehicle.receive` takes one decoded message (or pymavlink's ``BAD_DATA``/``UNKNOWN_*``
  objects for frames it could not decode) and reacts at the current instant;
- :meth:`Vehicle.advance_to` runs physics, control steps, the failsafe and telemetry up to a
  time.

Messages to send pile up in :meth:`Vehicle.take_outgoing` as pymavlink message objects; the
server packs them (sequence numbers, ids, signing) and owns sockets and clocks. So every
behaviour here is deterministic for a seed, and testable without a socket.
"""

from __future__ import annotations

import math
import struct
from pathlib import Path
from typing import Any

import numpy as np

from coaxgcs.contract.modes import (
    CONTROLLED_MODES,
    MODE_HOLD,
    MODE_OFFBOARD,
    MODE_ONBOARD_ATTITUDE,
)
from coaxgcs.errors import ConfigError
from coaxgcs.sitl import commands, param_effects
from coaxgcs.sitl import telemetry as tm
from coaxgcs.sitl.config import SitlSetup
from coaxgcs.sitl.core import Counters
from coaxgcs.sitl.disturbance import MODES, DisturbanceModel, DisturbanceSpec
from coaxgcs.sitl.onboard import OnboardController, build_onboard, default_eso_gain
from coaxgcs.sitl.params import ParamTable, build_specs
from coaxgcs.sitl.plant import OutputMapping, Plant, Sensor
from coaxgcs.wire.codec import euler_from_quaternion, mavlink
from controller.params import InvalidParameter, PwmMapping
from controller.types import Measurement

_ATTITUDE_ID = mavlink.MAVLINK_MSG_ID_ATTITUDE
#: Entries of the controller internals that come from the ControlOutput (d_hat .. x_pred).
_CTRL_HEAD_LEN = sum(n for name, n in tm.CTRL_ARRAY_LAYOUT[:8])
#: The largest |roll| / |pitch| reference the on-board controller accepts, rad.
MAX_TILT_RAD = 1.0
#: Tilt (angle of the body z axis from the vertical, roll and pitch together) at which the
#: simulated airframe counts as crashed; also keeps |pitch| off the Euler singularity.
CRASH_TILT_RAD = 1.45
#: At most one STATUSTEXT about refused bad input per this many seconds of vehicle time (a flood
#: of bad frames must not become a flood of replies); every refusal is still counted.
BAD_INPUT_TEXT_INTERVAL_S = 0.1
_SEV_INFO = mavlink.MAV_SEVERITY_INFO
_SEV_WARN = mavlink.MAV_SEVERITY_WARNING
_SEV_CRIT = mavlink.MAV_SEVERITY_CRITICAL


class Vehicle:
    """The simulated vehicle; see the module docstring. Its handlers (:mod:`.commands`,
    :mod:`.param_effects`) see it as a :class:`coaxgcs.sitl.core.VehicleCore`."""

    def __init__(
        self,
        setup: SitlSetup,
        *,
        seed: int = 0,
        params_file: Path | None = None,
        signing: bool = False,
    ) -> None:
        self.setup = setup
        s = setup.sitl
        self.sysid = s.vehicle.sysid
        self.compid = s.vehicle.compid
        self.seed = seed
        self.signing = signing
        self.rate_hz = s.plant.physics_rate_hz
        self.dt_s = 1.0 / self.rate_hz
        self.tick_us = 1e6 / self.rate_hz
        self.tick = 0
        self.counters = Counters()
        self.load_permille = 0  # set by the server
        self._out: list[Any] = []
        self._text_id = 0
        self._bad_input_text_tick = 0
        self.params_file = params_file

        inertia = setup.airframe.rigid_body.inertia_kg_m2
        boot = {sp.name: sp.default for sp in build_specs(setup, None)}
        gain = default_eso_gain(boot, setup.controller)
        self.params = ParamTable(build_specs(setup, gain))
        if params_file is not None:
            self.params.load(params_file)
        self.onboard: OnboardController = self._build_controller_or_config_error()

        true_inertia = tuple(j * k for j, k in zip(inertia, s.plant.inertia_scale, strict=True))
        self._dist_serial = 0
        self.plant = Plant(
            (true_inertia[0], true_inertia[1], true_inertia[2]),
            setup.airframe.actuator,
            self.rate_hz,
            self.new_disturbance(),
            history_steps=self.delay_steps(),
        )
        se = s.sensors
        self.sensor = Sensor(
            self.params["SIM_NOISE_ANG"],
            self.params["SIM_NOISE_RATE"],
            (self.params["SIM_BIAS_R"], self.params["SIM_BIAS_P"], se.angle_bias_rad[2]),
            se.rate_bias_rad_s,
            seed + 1,
        )
        try:
            self.output = self.output_mapping(self.params.snapshot())
        except InvalidParameter as exc:
            raise ConfigError(
                params_file or "parameters", f"PWM_*: {exc.field}", exc.problem
            ) from None
        self.armed = False
        self.mode = MODE_ONBOARD_ATTITUDE
        self.arm_tick = 0
        self.command_Nm: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self.pwm_us = self.output.pwm_us(self.command_Nm)
        self.reference_rad: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self.next_ctrl_tick = 0
        self.last_offboard_tick: int | None = None
        self.last_output: Any = None  # the latest ControlOutput
        self.streams: dict[int, tm.Stream] = {mid: tm.Stream(None) for mid in tm.STREAM_PARAMS}
        for mid, name in tm.STREAM_PARAMS.items():
            self.streams[mid].set_rate(self.params[name], 0.0)
        self.heartbeat = tm.Stream(tm.HEARTBEAT_INTERVAL_US, 0.0)
        self._process_events()

    # ------------------------------------------------------------------ time

    @property
    def time_s(self) -> float:
        """Simulated time since boot."""
        return self.tick * self.dt_s

    @property
    def time_boot_ms(self) -> int:
        return int(self.tick * self.tick_us // 1000)

    @property
    def time_usec(self) -> int:
        return int(self.tick * self.tick_us)

    def greet(self) -> None:
        """A ground station was heard for the first time (or over a new connection): the
        heartbeat is due at the next step instead of up to a second later, when the first
        one went out before anyone listened (on ``udpin`` or ``tcpin`` every start did)."""
        self.heartbeat.due_us = min(self.heartbeat.due_us, self.tick * self.tick_us)

    def send(self, msg: Any) -> None:
        """Queue ``msg`` (a pymavlink message object) for the ground station."""
        self._out.append(msg)

    def take_outgoing(self) -> list[Any]:
        """Messages to send, oldest first; the list is emptied."""
        out, self._out = self._out, []
        return out

    def _next_event_tick(self) -> int:
        nxt = self.heartbeat.due_tick(self.tick_us) or 0
        for st in self.streams.values():
            t = st.due_tick(self.tick_us)
            if t is not None and t < nxt:
                nxt = t
        if self.armed and self.mode in CONTROLLED_MODES:
            nxt = min(nxt, self.next_ctrl_tick)
        deadline = self._offboard_deadline()
        if deadline is not None:
            nxt = min(nxt, deadline)
        return max(nxt, self.tick)

    def next_event_s(self) -> float:
        """Simulated time of the next thing the vehicle will do by itself."""
        return self._next_event_tick() * self.dt_s

    def advance_to(self, t_s: float) -> None:
        """Run physics and every due event up to simulated time ``t_s``."""
        target = math.floor(t_s * self.rate_hz + 1e-6)
        while self.tick < target:
            nxt = min(max(self._next_event_tick(), self.tick + 1), target)
            steps = nxt - self.tick
            if self.armed:
                self.plant.run(steps, (self.tick - self.arm_tick) * self.dt_s)
            self.tick = nxt
            if self.armed:
                self._crash_check()
            self._process_events()

    def _crash_check(self) -> None:
        """A tumbling airframe (tilted beyond :data:`CRASH_TILT_RAD` about any horizontal axis,
        or non-finite) has crashed."""
        x = self.plant.x
        if all(math.isfinite(v) for v in x) and tilt_rad(x[0], x[1]) < CRASH_TILT_RAD:
            return
        self.counters.crashes += 1
        commands.disarm(self, 0)
        self.text(_SEV_CRIT, "Crash: attitude out of range, disarmed")

    def _process_events(self) -> None:
        now_us = self.tick * self.tick_us
        deadline = self._offboard_deadline()
        if deadline is not None and self.tick >= deadline:
            timeout = self.params.get_int("FS_OFFB_TO_MS")
            self._failsafe(f"Failsafe: no offboard command for {timeout} ms, HOLD")
        # ATTITUDE goes out before the control step, so its timing never waits for the solver;
        # the streams that show the controller's output follow the step.
        self._fire_stream(_ATTITUDE_ID, now_us)
        if self.armed and self.mode in CONTROLLED_MODES and self.tick >= self.next_ctrl_tick:
            self._control_step()
        if self.tick >= self.heartbeat.due_tick(self.tick_us):  # type: ignore[operator]
            self._out.append(tm.heartbeat(self.armed, self.mode))
            self.heartbeat.fire(now_us)
        for mid in self.streams:
            if mid != _ATTITUDE_ID:
                self._fire_stream(mid, now_us)

    def _fire_stream(self, mid: int, now_us: float) -> None:
        st = self.streams[mid]
        due = st.due_tick(self.tick_us)
        if due is not None and self.tick >= due:
            self._out.append(self.stream_message(mid))
            st.fire(now_us)

    # ------------------------------------------------------------------ plant and control

    def measurement(self) -> tuple[float, float, float, float, float, float]:
        """What the sensors read now."""
        return self.sensor.read(self.plant, self.tick)

    def set_command(self, torque_Nm: tuple[float, float, float]) -> None:
        self.command_Nm = torque_Nm
        self.pwm_us = self.output.pwm_us(torque_Nm)
        if self.armed:
            self.plant.servo_target_Nm = self.output.torque_of_pwm(self.pwm_us)

    def _control_step(self) -> None:
        m = self.measurement()
        out = self.onboard.controller.step(
            Measurement(np.array(m[:3]), np.array(m[3:])), np.array(self.reference_rad)
        )
        self.last_output = out
        if not out.ok:
            self.counters.controller_fallbacks += 1
        u = out.u_Nm
        self.set_command((float(u[0]), float(u[1]), float(u[2])))
        self.next_ctrl_tick = self.tick + self._ctrl_ticks()

    def _ctrl_ticks(self) -> int:
        return max(1, round(self.onboard.config.sample_time_s * self.rate_hz))

    def start_controller(self) -> None:
        m = self.measurement()
        self.onboard.controller.reset(np.array(m))
        self.last_output = None
        self.next_ctrl_tick = self.tick

    def _offboard_deadline(self) -> int | None:
        if not (self.armed and self.mode == MODE_OFFBOARD) or self.last_offboard_tick is None:
            return None
        timeout_ticks = self.params.get_int("FS_OFFB_TO_MS") * self.rate_hz // 1000
        return self.last_offboard_tick + max(1, timeout_ticks)

    def _failsafe(self, text: str) -> None:
        self.counters.offboard_failsafes += 1
        self.text(_SEV_CRIT, text)
        self.reference_rad = (0.0, 0.0, self.measurement()[2])
        self.mode = MODE_HOLD
        self.last_offboard_tick = None
        self.start_controller()
        self._control_step()

    def new_disturbance(self) -> DisturbanceModel:
        p = self.params
        spec = DisturbanceSpec(
            mode=MODES[p.get_int("DIST_MODE")],
            constant_rad_s2=(p["DIST_ROLL"], p["DIST_PITCH"], p["DIST_YAW"]),
            sine_amplitude_rad_s2=p["DIST_SIN_AMP"],
            sine_frequency_hz=p["DIST_SIN_HZ"],
            gust_std_rad_s2=p["DIST_GUST"],
            gust_bandwidth_hz=p["DIST_GUST_HZ"],
        )
        self._dist_serial += 1
        return DisturbanceModel(spec, self.dt_s, self.seed * 1000 + self._dist_serial)

    def delay_steps(self) -> int:
        return self.params.get_int("SIM_DELAY_MS") * self.rate_hz // 1000

    @staticmethod
    def output_mapping(v: dict[str, float]) -> OutputMapping:
        pwm = PwmMapping(
            neutral_us=(v["PWM_NEUTRAL_1"], v["PWM_NEUTRAL_2"], v["PWM_NEUTRAL_3"]),
            us_per_Nm=(v["PWM_US_NM_1"], v["PWM_US_NM_2"], v["PWM_US_NM_3"]),
            min_us=v["PWM_MIN"],
            max_us=v["PWM_MAX"],
        )
        return OutputMapping((v["AF_TLIM_R"], v["AF_TLIM_P"], v["AF_TLIM_Y"]), pwm)

    def _build_controller_or_config_error(self) -> OnboardController:
        try:
            return build_onboard(self.controller_values(), self.setup.controller, self.rate_hz)
        except InvalidParameter as exc:
            where = self.params_file if self.params_file is not None else "parameters"
            raise ConfigError(where, exc.field, exc.problem) from None

    def controller_values(self) -> dict[str, float]:
        return {
            sp.name: self.params[sp.name] for sp in self.params.specs if sp.group == "controller"
        }

    # ------------------------------------------------------------------ telemetry

    def stream_message(self, mid: int) -> Any:
        if mid == mavlink.MAVLINK_MSG_ID_ATTITUDE:
            return tm.attitude(self.time_boot_ms, self.measurement())
        if mid == mavlink.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW:
            return tm.servo_output_raw(self.time_usec, self.pwm_us)
        if mid == mavlink.MAVLINK_MSG_ID_ATTITUDE_TARGET:
            rates = (0.0, 0.0, 0.0)
            out = self.last_output
            if out is not None and out.x_pred is not None:
                rates = (float(out.x_pred[3]), float(out.x_pred[4]), float(out.x_pred[5]))
            return tm.attitude_target(self.time_boot_ms, self.reference_rad, rates)
        if mid == mavlink.MAVLINK_MSG_ID_SYS_STATUS:
            c = self.counters
            return tm.sys_status(
                self.armed,
                self.load_permille,
                c.bad_frames,
                0,
                (c.signing_rejected, c.unknown_messages + c.wrong_target + c.invalid_commands,
                 c.offboard_failsafes, c.controller_fallbacks),
            )  # fmt: skip
        return tm.controller_internals(self.time_usec, self._internals())

    def _internals(self) -> list[float]:
        out = self.last_output

        def vec(v: Any, n: int) -> list[float]:
            return [float(x) for x in v] if v is not None else [math.nan] * n

        if out is None:
            head = [math.nan] * _CTRL_HEAD_LEN
        else:
            head = [
                *vec(out.d_hat, 3),
                out.solve_time_s,
                *vec(out.u_Nm, 3),
                1.0 if out.ok else 0.0,
                *vec(out.x_s, 6),
                *vec(out.u_s, 3),
                *vec(out.y_s, 3),
                *vec(out.x_pred, 6),
            ]
        return [
            *head,
            *self.reference_rad,
            self.params["CTRL_REV"],
            float(self.counters.controller_fallbacks),
            float(self.mode),
        ]

    def text(self, severity: int, text: str) -> None:
        self._text_id = self._text_id % 65535 + 1
        self._out.extend(tm.statustext(severity, text, self._text_id))

    def refuse_bad_input(self, text: str) -> None:
        """Count a message or command refused for NaN, infinite or out-of-range fields, and say
        why in a STATUSTEXT (at most one per :data:`BAD_INPUT_TEXT_INTERVAL_S`)."""
        self.counters.invalid_commands += 1
        if self.tick >= self._bad_input_text_tick:
            self.text(_SEV_WARN, text)
            self._bad_input_text_tick = self.tick + max(
                1, round(BAD_INPUT_TEXT_INTERVAL_S * self.rate_hz)
            )

    # ------------------------------------------------------------------ receive

    def receive(self, msg: Any) -> None:
        """React to one received message (or undecodable frame) at the current time."""
        kind = msg.get_type()
        if kind == "BAD_DATA":
            reason = str(getattr(msg, "reason", ""))
            if "signature" in reason.lower():
                self.counters.signing_rejected += 1
            else:
                self.counters.bad_frames += 1
            return
        if kind.startswith("UNKNOWN"):
            self.counters.unknown_messages += 1
            return
        self.counters.messages_received += 1
        handler = _HANDLERS.get(kind)
        if handler is None:
            return
        target_sys = getattr(msg, "target_system", None)
        target_comp = getattr(msg, "target_component", None)
        if (target_sys not in (None, 0, self.sysid)) or (target_comp not in (None, 0, self.compid)):
            self.counters.wrong_target += 1
            return
        try:
            handler(self, msg)
        except (ArithmeticError, ValueError, TypeError, struct.error) as exc:
            # Every handler validates its fields; this net only keeps a missed case from ending
            # the vehicle (the fuzz tests assert it never catches anything).
            self.counters.handler_faults += 1
            self.text(_SEV_CRIT, f"{kind}: refused: {type(exc).__name__}")
            if kind in ("COMMAND_LONG", "COMMAND_INT"):
                self._ack(msg, msg.command, mavlink.MAV_RESULT_FAILED)

    def _ack(self, msg: Any, command: int, result: int) -> None:
        src = msg.get_srcSystem(), msg.get_srcComponent()
        self._out.append(tm.command_ack(command, result, src[0], src[1]))

    def _on_command(self, msg: Any) -> None:
        result = commands.handle(self, msg)
        self._ack(msg, msg.command, result)

    def _on_param_request_list(self, msg: Any) -> None:
        n = len(self.params)
        for i, sp in enumerate(self.params.specs):
            self._out.append(
                tm.param_value(sp.name, self.params.value_at(i), sp.kind == "int", n, i)
            )

    def _send_param(self, name: str) -> None:
        i = self.params.index(name)
        sp = self.params.specs[i]
        self._out.append(
            tm.param_value(name, self.params.value_at(i), sp.kind == "int", len(self.params), i)
        )

    def _on_param_request_read(self, msg: Any) -> None:
        if msg.param_index >= 0:
            if msg.param_index >= len(self.params):
                self.text(_SEV_WARN, f"PARAM_REQUEST_READ: no index {msg.param_index}")
                return
            self._send_param(self.params.specs[msg.param_index].name)
            return
        name = _param_name(msg.param_id)
        if name not in self.params:
            self.text(_SEV_WARN, f"{name}: unknown parameter")
            return
        self._send_param(name)

    def _on_param_set(self, msg: Any) -> None:
        name = _param_name(msg.param_id)
        problem = param_effects.set_param(self, name, float(msg.param_value))
        if problem is not None:
            self.counters.params_refused += 1
            self.text(_SEV_WARN, f"{name}: refused: {problem}")
            if name not in self.params:
                return
        self._send_param(name)

    def _on_timesync(self, msg: Any) -> None:
        if msg.tc1 == 0:
            self._out.append(mavlink.MAVLink_timesync_message(self.time_usec * 1000, msg.ts1))

    def _on_set_attitude_target(self, msg: Any) -> None:
        if self.mode != MODE_ONBOARD_ATTITUDE:
            return
        if msg.type_mask & mavlink.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE:
            return
        q = [float(v) for v in msg.q]
        n = math.sqrt(sum(v * v for v in q)) if all(math.isfinite(v) for v in q) else math.nan
        if not (0.9 <= n <= 1.1):
            self.counters.invalid_commands += 1
            self.text(_SEV_WARN, "SET_ATTITUDE_TARGET refused: q not a unit quaternion")
            return
        ref = euler_from_quaternion(q)
        if abs(ref[0]) > MAX_TILT_RAD or abs(ref[1]) > MAX_TILT_RAD:
            self.counters.invalid_commands += 1
            self.text(_SEV_WARN, f"SET_ATTITUDE_TARGET refused: tilt beyond {MAX_TILT_RAD} rad")
            return
        self.reference_rad = ref

    def _on_set_actuator_control_target(self, msg: Any) -> None:
        if not (self.armed and self.mode == MODE_OFFBOARD):
            return
        c = [float(v) for v in msg.controls[:3]]
        if msg.group_mlx != 0 or not all(math.isfinite(v) and -1.0 <= v <= 1.0 for v in c):
            self.counters.invalid_commands += 1
            self._failsafe("Failsafe: offboard command NaN or out of range, HOLD")
            return
        lim = self.output.torque_limit_Nm
        self.set_command((c[0] * lim[0], c[1] * lim[1], c[2] * lim[2]))
        self.last_offboard_tick = self.tick

    def _on_set_mode(self, msg: Any) -> None:
        commands.set_mode(self, msg.custom_mode)


def tilt_rad(roll: float, pitch: float) -> float:
    """Angle between the body z axis and the vertical for ZYX Euler ``roll``, ``pitch``."""
    return math.acos(max(-1.0, min(1.0, math.cos(roll) * math.cos(pitch))))


def _param_name(raw: Any) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return str(raw).rstrip("\x00")


_HANDLERS = {
    "COMMAND_LONG": Vehicle._on_command,
    "COMMAND_INT": Vehicle._on_command,
    "PARAM_REQUEST_LIST": Vehicle._on_param_request_list,
    "PARAM_REQUEST_READ": Vehicle._on_param_request_read,
    "PARAM_SET": Vehicle._on_param_set,
    "TIMESYNC": Vehicle._on_timesync,
    "SET_ATTITUDE_TARGET": Vehicle._on_set_attitude_target,
    "SET_ACTUATOR_CONTROL_TARGET": Vehicle._on_set_actuator_control_target,
    "SET_MODE": Vehicle._on_set_mode,
}
