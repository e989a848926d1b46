"""What an accepted PARAM_SET does to the vehicle, and the atomic controller rebuild.

A set is checked (known name, type, range), stored, and then takes effect; if the effect fails
(a PWM mapping with min >= max, a controller that cannot be built), the old value is restored and
the set is refused. So the parameter table never holds a value the vehicle does not act on,
except for staged controller parameters, which wait for ``CTRL_REV`` by design.
"""

from __future__ import annotations

from coaxgcs.contract.modes import CONTROLLED_MODES
from coaxgcs.params.encoding import f32
from coaxgcs.sitl import telemetry as tm
from coaxgcs.sitl.core import VehicleCore
from coaxgcs.sitl.onboard import build_onboard
from coaxgcs.wire.codec import mavlink
from controller.params import InvalidParameter


def set_param(v: VehicleCore, name: str, value: float) -> str | None:
    """Set ``name`` to ``value`` on ``v``; the reason for a refusal, or None when accepted."""
    problem = v.params.problem(name, value) or _beyond_actuators(v, name, value)
    if problem is not None:
        return problem
    spec = v.params.spec(name)
    old = v.params[name]
    if spec.group == "apply":
        problem = apply_controller(v, round(value))
        if problem is not None:
            return problem
        v.params.set(name, value)
    elif spec.group == "controller":
        v.params.set(name, value)
        if v.params.get_int("CTRL_AUTOAPPLY"):
            problem = apply_controller(v, v.params.get_int("CTRL_REV"))
            if problem is not None:
                v.params.set(name, old)
                return problem
    else:
        v.params.set(name, value)
        problem = apply_live(v, name)
        if problem is not None:
            v.params.set(name, old)
            apply_live(v, name)
            return problem
    if v.params_file is not None:
        v.params.save(v.params_file)
    return None


def _beyond_actuators(v: VehicleCore, name: str, value: float) -> str | None:
    """An MPC input bound beyond the vehicle's own torque limit (``AF_TLIM_*``, its state: the
    contract's ranges cannot know it) would plan torques the actuators do not deliver; refused
    unless the SITL is set to let its MPC plan beyond the airframe."""
    if not name.startswith("MPC_UMAX_") or not v.setup.sitl.controller.limit_inputs_to_airframe:
        return None
    limit_name = "AF_TLIM_" + name.removeprefix("MPC_UMAX_")
    limit = v.params[limit_name]
    if f32(value) > limit:
        return f"{name}={value:g} > {limit_name}={limit:g}"  # STATUSTEXT: 50 characters
    return None


def apply_controller(v: VehicleCore, rev: int) -> str | None:
    """Rebuild the on-board controller from the staged values and swap it in at once."""
    try:
        new = build_onboard(v.controller_values(), v.setup.controller, v.rate_hz)
    except InvalidParameter as exc:
        return f"{exc.field}: {exc.problem}"
    v.onboard = new
    v.counters.controller_rebuilds += 1
    if v.armed and v.mode in CONTROLLED_MODES:
        v.start_controller()
    cfg = new.config
    v.text(
        mavlink.MAV_SEVERITY_INFO,
        f"Controller rev {rev} applied: Ts {cfg.sample_time_s * 1000:g} ms, N {cfg.mpc.horizon}",
    )
    return None


def apply_live(v: VehicleCore, name: str) -> str | None:
    """Make a live parameter's new value take effect."""
    if name.startswith(("AF_TLIM_", "PWM_")):
        try:
            v.output = v.output_mapping(v.params.snapshot())
        except InvalidParameter as exc:
            return f"PWM mapping: {exc.problem}"
        v.set_command(v.command_Nm)
    elif name.startswith("SR_"):
        for mid, pname in tm.STREAM_PARAMS.items():
            if pname == name:
                v.streams[mid].set_rate(v.params[name], v.tick * v.tick_us)
    elif name.startswith("DIST_"):
        v.plant.disturbance = v.new_disturbance()
    elif name == "SIM_DELAY_MS":
        v.plant.set_history(v.delay_steps())
    elif name.startswith("SIM_"):
        s = v.sensor
        s.angle_noise_rad = v.params["SIM_NOISE_ANG"]
        s.rate_noise_rad_s = v.params["SIM_NOISE_RATE"]
        s.angle_bias_rad = (v.params["SIM_BIAS_R"], v.params["SIM_BIAS_P"], s.angle_bias_rad[2])
    return None
