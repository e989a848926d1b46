"""The parameter table of this project's vehicle: names, types, ranges, groups, meanings, the
enum tables behind integer parameters, and the one mapping from a controller configuration to
the controller parameters (README, "MAVLink contract", Parameters).

The SITL serves this table (boot values from its configuration: :mod:`coaxgcs.sitl.params`);
gain upload writes :func:`controller_parameters`; the console checks values against
:func:`table` before it sends them. Nothing here knows the SITL's configuration.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Literal

from controller.params import ONBOARD_HORIZON_RANGE, ControllerConfig

Kind = Literal["int", "float"]
Group = Literal["controller", "live", "apply"]

#: MAVLink's PARAM_VALUE.param_id is 16 bytes, not necessarily NUL-terminated.
MAX_NAME_LEN = 16
#: Indices into the ESO gain matrix L_c (9 rows x up to 6 measured columns).
ESO_ROWS = 9
ESO_COLS = 6
ESO_POLES = 9
AXES = ("R", "P", "Y")
#: Integer parameter value -> meaning (the value is the index).
ESO_TUNINGS = ("poles", "bandwidth", "gain")
ESO_MEASURED = ("angles", "angles_and_rates")
SS_SETS = ("linearized", "exact")
INITIAL_STATES = ("auto", "measured", "estimated")
DISTURBANCE_MODES: tuple[str, ...] = ("none", "paper", "constant", "sinusoid", "fan")
#: ESO_TUNE value: L_c is taken as given in ESO_L_r_c (what gain upload sends).
ESO_TUNE_GAIN = ESO_TUNINGS.index("gain")
#: Setting it rebuilds the on-board controller from the staged values.
APPLY_PARAM = "CTRL_REV"
#: The vehicle's MPC horizon range (MPC_N): the on-board QP must solve within a control period.
#: The controller package owns the number (controller.params.ONBOARD_HORIZON_RANGE).
MPC_HORIZON_RANGE = ONBOARD_HORIZON_RANGE


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: name, type, range (inclusive), boot value, kind and a one-line meaning."""

    name: str
    kind: Kind
    default: float
    lo: float
    hi: float
    group: Group
    doc: str

    def __post_init__(self) -> None:
        if len(self.name) > MAX_NAME_LEN:  # a bug in the table, not bad input
            raise ValueError(f"parameter name longer than {MAX_NAME_LEN}: {self.name}")

    def problem(self, value: float) -> str | None:
        """Why ``value`` is refused, or None if it is acceptable."""
        if not math.isfinite(value):
            return f"{self.name}={value} is not a finite number"
        if self.kind == "int" and value != round(value):
            return f"{self.name}={value:g} is not an integer"
        if not (self.lo <= value <= self.hi):
            return f"{self.name}={value:g} out of range [{self.lo:g}, {self.hi:g}]"
        return None


def eso_gain_name(row: int, col: int) -> str:
    """Parameter name of ``L_c[row, col]``."""
    return f"ESO_L_{row}_{col}"


def _rows() -> Iterator[tuple[str, Kind, float, float, Group, str]]:
    """(name, kind, lo, hi, group, meaning) of every parameter, in the vehicle's index order."""
    c: Group = "controller"
    live: Group = "live"
    yield "CTRL_REV", "int", 0, 16_000_000, "apply", "set to apply staged controller params"
    yield "CTRL_AUTOAPPLY", "int", 0, 1, live, "1: apply each controller param at once"
    yield "CTRL_TS", "float", 0.002, 0.1, c, "control period, s"
    yield "CTRL_USE_DHAT", "int", 0, 1, c, "1: MPC uses the ESO's d_hat"
    yield "ESO_TUNE", "int", 0, 2, c, "0 poles, 1 bandwidth, 2 gain"
    yield "ESO_MEAS", "int", 0, 1, c, "0 angles, 1 +rates"
    for i in range(1, ESO_POLES + 1):
        yield f"ESO_P{i}_RE", "float", -1000.0, -0.01, c, f"ESO pole {i} real part, 1/s"
        yield f"ESO_P{i}_IM", "float", -1000.0, 1000.0, c, f"ESO pole {i} imaginary part, 1/s"
    for axis in AXES:
        yield f"ESO_BW_{axis}", "float", 0.1, 500.0, c, "ESO bandwidth, rad/s"
    for r in range(ESO_ROWS):
        for col in range(ESO_COLS):
            yield eso_gain_name(r, col), "float", -1e7, 1e7, c, f"ESO gain L_c[{r},{col}]"
    yield "MPC_N", "int", *MPC_HORIZON_RANGE, c, "MPC horizon, steps"
    for i in range(1, 7):
        yield f"MPC_Q{i}", "float", 0.0, 1e6, c, f"MPC state weight Q[{i - 1}]"
    for i in range(1, 4):
        yield f"MPC_R{i}", "float", 1e-6, 1e6, c, f"MPC input weight R[{i - 1}]"
    for i in range(1, 4):
        yield f"MPC_S{i}", "float", 1e-6, 1e6, c, f"MPC output weight S[{i - 1}]"
    for axis in AXES:
        yield f"MPC_UMAX_{axis}", "float", 0.01, 100.0, c, "MPC input bound, N·m"
    yield "MPC_SS_MARGIN", "float", 0.01, 1.0, c, "u^s share of bounds"
    yield "MPC_SS_SET", "int", 0, 1, c, "0 lin, 1 exact"
    yield "MPC_X0", "int", 0, 2, c, "0 auto 1 meas 2 est"
    yield "OSQP_EPS_ABS", "float", 1e-9, 1.0, c, "OSQP absolute tolerance"
    yield "OSQP_EPS_REL", "float", 1e-9, 1.0, c, "OSQP relative tolerance"
    yield "OSQP_MAX_ITER", "int", 1, 100_000, c, "OSQP iteration limit"
    for name in ("AF_JX", "AF_JY", "AF_JZ"):
        yield name, "float", 1e-4, 10.0, c, "inertia the controller assumes, kg·m²"
    for axis in AXES:
        yield (f"AF_TLIM_{axis}", "float", 0.01, 100.0, live,
               "output torque limit (and off-board scale), N·m")  # fmt: skip
    for i in range(1, 4):
        yield f"PWM_NEUTRAL_{i}", "float", 500.0, 2500.0, live, f"servo{i} PWM at zero torque, µs"
        yield f"PWM_US_NM_{i}", "float", -5000.0, 5000.0, live, f"servo{i} µs per N·m (non-zero)"
    yield "PWM_MIN", "float", 500.0, 2500.0, live, "lowest PWM output, µs"
    yield "PWM_MAX", "float", 500.0, 2500.0, live, "highest PWM output, µs"
    yield "FS_OFFB_TO_MS", "int", 10, 5000, live, "off-board command timeout, ms"
    yield "ARM_LEVEL_DEG", "float", 0.5, 90.0, live, "pre-arm: max |roll|, |pitch|, deg"
    yield "SR_ATTITUDE", "float", 0.0, 500.0, live, "ATTITUDE rate, Hz"
    yield "SR_SERVO", "float", 0.0, 500.0, live, "SERVO_OUTPUT_RAW rate, Hz"
    yield "SR_ATT_TARGET", "float", 0.0, 500.0, live, "ATTITUDE_TARGET, Hz"
    yield "SR_SYS_STATUS", "float", 0.0, 500.0, live, "SYS_STATUS rate, Hz"
    yield "SR_CTRL", "float", 0.0, 500.0, live, "DEBUG_FLOAT_ARRAY rate, Hz"
    yield ("DIST_MODE", "int", 0, len(DISTURBANCE_MODES) - 1, live,
           "0 none 1 paper 2 const 3 sine 4 fan")  # fmt: skip
    for axis in ("ROLL", "PITCH", "YAW"):
        yield (f"DIST_{axis}", "float", -100.0, 100.0, live,
               f"constant disturbance on {axis.lower()}, rad/s²")  # fmt: skip
    yield "DIST_SIN_AMP", "float", -100.0, 100.0, live, "roll sine, rad/s²"
    yield "DIST_SIN_HZ", "float", 0.0, 50.0, live, "roll sine frequency, Hz"
    yield "DIST_GUST", "float", 0.0, 100.0, live, "fan gust std, rad/s²"
    yield "DIST_GUST_HZ", "float", 0.01, 50.0, live, "fan gust corner, Hz"
    yield "SIM_NOISE_ANG", "float", 0.0, 0.5, live, "angle noise std, rad"
    yield "SIM_NOISE_RATE", "float", 0.0, 5.0, live, "rate noise std, rad/s"
    yield "SIM_BIAS_R", "float", -1.0, 1.0, live, "roll sensor bias, rad"
    yield "SIM_BIAS_P", "float", -1.0, 1.0, live, "pitch sensor bias, rad"
    yield "SIM_DELAY_MS", "int", 0, 200, live, "sensor delay, ms"


def table(defaults: Mapping[str, float] | None = None) -> list[ParamSpec]:
    """Every parameter in index order, with boot values from ``defaults`` (0 where absent)."""
    values = defaults or {}
    return [
        ParamSpec(name, kind, float(values.get(name, 0.0)), float(lo), float(hi), group, doc)
        for name, kind, lo, hi, group, doc in _rows()
    ]


def problems(values: Mapping[str, float]) -> list[str]:
    """Why the vehicle contract refuses each of ``values`` (unknown name, type or range), in
    the order given; empty when every value is acceptable."""
    specs = {s.name: s for s in table()}
    out: list[str] = []
    for name, value in values.items():
        spec = specs.get(name)
        problem = f"unknown parameter {name!r}" if spec is None else spec.problem(value)
        if problem is not None:
            out.append(problem)
    return out


def controller_parameters(
    controller: ControllerConfig,
    inertia_kg_m2: Sequence[float],
    *,
    eso_tuning: int,
    eso_gain: Sequence[Sequence[float]] | None,
    input_limit_Nm: Sequence[float],
) -> dict[str, float]:
    """The staged controller parameters (``CTRL_TS`` .. ``AF_J*``, table order; not
    ``CTRL_REV`` nor ``CTRL_USE_DHAT``, which no controller file sets) that make the vehicle
    build ``controller``: the one config-to-parameter map.

    ``eso_gain`` fills ``ESO_L_r_c`` (columns it lacks are 0, so the table says what flies);
    ``input_limit_Nm`` are the MPC input bounds to send (the caller decides how the controller
    file's bound and the airframe's torque limit combine).
    """
    c = controller
    gain = [list(row) for row in eso_gain] if eso_gain is not None else []
    values: dict[str, float] = {
        "CTRL_TS": c.sample_time_s,
        "ESO_TUNE": float(eso_tuning),
        "ESO_MEAS": float(ESO_MEASURED.index(c.eso.measured)),
    }
    for i, (re, im) in enumerate(c.eso.poles, start=1):
        values[f"ESO_P{i}_RE"] = re
        values[f"ESO_P{i}_IM"] = im
    for axis, bw in zip(AXES, c.eso.bandwidth_rad_s, strict=True):
        values[f"ESO_BW_{axis}"] = bw
    for r in range(ESO_ROWS):
        for col in range(ESO_COLS):
            ok = r < len(gain) and col < len(gain[r])
            values[eso_gain_name(r, col)] = float(gain[r][col]) if ok else 0.0
    values["MPC_N"] = float(c.mpc.horizon)
    for i, q in enumerate(c.mpc.q_diag, start=1):
        values[f"MPC_Q{i}"] = q
    for i, r_ in enumerate(c.mpc.r_diag, start=1):
        values[f"MPC_R{i}"] = r_
    for i, s_ in enumerate(c.mpc.s_diag, start=1):
        values[f"MPC_S{i}"] = s_
    for axis, lim in zip(AXES, input_limit_Nm, strict=True):
        values[f"MPC_UMAX_{axis}"] = float(lim)
    values["MPC_SS_MARGIN"] = c.mpc.steady_state_margin
    values["MPC_SS_SET"] = float(SS_SETS.index(c.mpc.steady_state_set))
    values["MPC_X0"] = float(INITIAL_STATES.index(c.mpc.initial_state))
    values["OSQP_EPS_ABS"] = c.solver.eps_abs
    values["OSQP_EPS_REL"] = c.solver.eps_rel
    values["OSQP_MAX_ITER"] = float(c.solver.max_iter)
    for name, j in zip(("AF_JX", "AF_JY", "AF_JZ"), inertia_kg_m2, strict=True):
        values[name] = float(j)
    return values
