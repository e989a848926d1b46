"""The vehicle's parameter table: typed, ranged, with boot defaults from the SITL config.

Two kinds of parameter (README, "MAVLink contract"):

- *live* parameters (output mapping, failsafe, streams, disturbance, sensors) act on the next
  physics step after an accepted PARAM_SET;
- *controller* parameters (``CTRL_TS``, ``ESO_*``, ``MPC_*``, ``OSQP_*``, ``AF_J*``) are staged:
  the running controller keeps its values until ``CTRL_REV`` is set, which rebuilds the whole
  controller from the staged values at once, between two control steps (or refuses, naming the
  bad value, and keeps the old controller). ``CTRL_AUTOAPPLY = 1`` rebuilds after every accepted
  controller parameter instead.

MAVLink carries every value as a float32; integer parameters use the C-cast convention
(``float(value)``, as ArduPilot does), and every stored value is rounded to float32 so that the
PARAM_VALUE echo equals what the ground station sent.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from coaxgcs.errors import ConfigError
from coaxgcs.params import parmfile
from coaxgcs.params.encoding import f32
from coaxgcs.sitl.config import SitlSetup
from coaxgcs.sitl.disturbance import MODES

Kind = Literal["int", "float"]
Group = Literal["controller", "live", "apply"]

#: MAVLink's PARAM_VALUE.param_id is 16 bytes, not necessarily NUL-terminated.
MAX_NAME_LEN = 16

#: Indices into the ESO gain matrix L_c (9 rows x up to 6 measured columns).
ESO_ROWS = 9
ESO_COLS = 6

AXES = ("R", "P", "Y")
ESO_TUNINGS = ("poles", "bandwidth", "gain")
ESO_MEASURED = ("angles", "angles_and_rates")
SS_SETS = ("linearized", "exact")
INITIAL_STATES = ("auto", "measured", "estimated")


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


def build_specs(setup: SitlSetup, eso_gain: Iterable[Iterable[float]] | None) -> list[ParamSpec]:
    """Every parameter with its boot value from ``setup``; ``eso_gain`` fills ``ESO_L_*``."""
    s, af, cc = setup.sitl, setup.airframe, setup.controller
    specs: list[ParamSpec] = []

    def add(
        name: str, kind: Kind, default: float, lo: float, hi: float, group: Group, doc: str
    ) -> None:
        specs.append(ParamSpec(name, kind, f32(float(default)), lo, hi, group, doc))

    c: Group = "controller"
    add("CTRL_REV", "int", 0, 0, 16_000_000, "apply", "set to apply staged controller params")
    add("CTRL_AUTOAPPLY", "int", 0, 0, 1, "live", "1: apply each controller param at once")
    add("CTRL_TS", "float", s.controller.sample_time_s, 0.002, 0.1, c, "control period, s")
    add("CTRL_USE_DHAT", "int", 1, 0, 1, c, "1: MPC uses the ESO's d_hat")
    add(
        "ESO_TUNE", "int", ESO_TUNINGS.index(cc.eso.tuning), 0, 2, c, "0 poles, 1 bandwidth, 2 gain"
    )
    add("ESO_MEAS", "int", ESO_MEASURED.index(cc.eso.measured), 0, 1, c, "0 angles, 1 +rates")
    for i, (re, im) in enumerate(cc.eso.poles, start=1):
        add(f"ESO_P{i}_RE", "float", re, -1000.0, -0.01, c, f"ESO pole {i} real part, 1/s")
        add(f"ESO_P{i}_IM", "float", im, -1000.0, 1000.0, c, f"ESO pole {i} imaginary part, 1/s")
    for i, axis in enumerate(AXES):
        add(
            f"ESO_BW_{axis}",
            "float",
            cc.eso.bandwidth_rad_s[i],
            0.1,
            500.0,
            c,
            "ESO bandwidth, rad/s",
        )
    gain = [list(row) for row in eso_gain] if eso_gain is not None else []
    for r in range(ESO_ROWS):
        for col in range(ESO_COLS):
            v = gain[r][col] if r < len(gain) and col < len(gain[r]) else 0.0
            add(eso_gain_name(r, col), "float", v, -1e7, 1e7, c, f"ESO gain L_c[{r},{col}]")
    add("MPC_N", "int", cc.mpc.horizon, 1, 30, c, "MPC horizon, steps")
    for i, q in enumerate(cc.mpc.q_diag, start=1):
        add(f"MPC_Q{i}", "float", q, 0.0, 1e6, c, f"MPC state weight Q[{i - 1}]")
    for i, r_ in enumerate(cc.mpc.r_diag, start=1):
        add(f"MPC_R{i}", "float", r_, 1e-6, 1e6, c, f"MPC input weight R[{i - 1}]")
    for i, s_ in enumerate(cc.mpc.s_diag, start=1):
        add(f"MPC_S{i}", "float", s_, 1e-6, 1e6, c, f"MPC output weight S[{i - 1}]")
    for i, axis in enumerate(AXES):
        lim = cc.mpc.input_limit_Nm[i]
        if s.controller.limit_inputs_to_airframe:
            lim = min(lim, af.actuator.torque_limit_Nm[i])
        add(f"MPC_UMAX_{axis}", "float", lim, 0.01, 100.0, c, "MPC input bound, N·m")
    add("MPC_SS_MARGIN", "float", cc.mpc.steady_state_margin, 0.01, 1.0, c, "u^s share of bounds")
    add("MPC_SS_SET", "int", SS_SETS.index(cc.mpc.steady_state_set), 0, 1, c, "0 lin, 1 exact")
    add("MPC_X0", "int", INITIAL_STATES.index(cc.mpc.initial_state), 0, 2, c, "0 auto 1 meas 2 est")
    add("OSQP_EPS_ABS", "float", cc.solver.eps_abs, 1e-9, 1.0, c, "OSQP absolute tolerance")
    add("OSQP_EPS_REL", "float", cc.solver.eps_rel, 1e-9, 1.0, c, "OSQP relative tolerance")
    add("OSQP_MAX_ITER", "int", cc.solver.max_iter, 1, 100_000, c, "OSQP iteration limit")
    for name, j in zip(("AF_JX", "AF_JY", "AF_JZ"), af.rigid_body.inertia_kg_m2, strict=True):
        add(name, "float", j, 1e-4, 10.0, c, "inertia the controller assumes, kg·m²")

    live: Group = "live"
    for i, axis in enumerate(AXES):
        add(f"AF_TLIM_{axis}", "float", af.actuator.torque_limit_Nm[i], 0.01, 100.0, live,
            "output torque limit (and off-board scale), N·m")  # fmt: skip
    for i in range(3):
        add(f"PWM_NEUTRAL_{i + 1}", "float", af.pwm.neutral_us[i], 500.0, 2500.0, live,
            f"servo{i + 1} PWM at zero torque, µs")  # fmt: skip
        add(f"PWM_US_NM_{i + 1}", "float", af.pwm.us_per_Nm[i], -5000.0, 5000.0, live,
            f"servo{i + 1} µs per N·m (non-zero)")  # fmt: skip
    add("PWM_MIN", "float", af.pwm.min_us, 500.0, 2500.0, live, "lowest PWM output, µs")
    add("PWM_MAX", "float", af.pwm.max_us, 500.0, 2500.0, live, "highest PWM output, µs")
    add("FS_OFFB_TO_MS", "int", s.failsafe.offboard_timeout_ms, 10, 5000, live,
        "off-board command timeout, ms")  # fmt: skip
    add("ARM_LEVEL_DEG", "float", s.failsafe.arm_level_limit_deg, 0.5, 90.0, live,
        "pre-arm: max |roll|, |pitch|, deg")  # fmt: skip
    st = s.streams
    add("SR_ATTITUDE", "float", st.attitude_hz, 0.0, 500.0, live, "ATTITUDE rate, Hz")
    add("SR_SERVO", "float", st.servo_output_raw_hz, 0.0, 500.0, live, "SERVO_OUTPUT_RAW rate, Hz")
    add("SR_ATT_TARGET", "float", st.attitude_target_hz, 0.0, 500.0, live, "ATTITUDE_TARGET, Hz")
    add("SR_SYS_STATUS", "float", st.sys_status_hz, 0.0, 500.0, live, "SYS_STATUS rate, Hz")
    add("SR_CTRL", "float", st.controller_hz, 0.0, 500.0, live, "DEBUG_FLOAT_ARRAY rate, Hz")
    d = s.disturbance
    add("DIST_MODE", "int", MODES.index(d.mode), 0, len(MODES) - 1, live,
        "0 none 1 paper 2 const 3 sine 4 fan")  # fmt: skip
    for i, axis in enumerate(("ROLL", "PITCH", "YAW")):
        add(f"DIST_{axis}", "float", d.constant_rad_s2[i], -100.0, 100.0, live,
            f"constant disturbance on {axis.lower()}, rad/s²")  # fmt: skip
    add("DIST_SIN_AMP", "float", d.sine_amplitude_rad_s2, -100.0, 100.0, live, "roll sine, rad/s²")
    add("DIST_SIN_HZ", "float", d.sine_frequency_hz, 0.0, 50.0, live, "roll sine frequency, Hz")
    add("DIST_GUST", "float", d.gust_std_rad_s2, 0.0, 100.0, live, "fan gust std, rad/s²")
    add("DIST_GUST_HZ", "float", d.gust_bandwidth_hz, 0.01, 50.0, live, "fan gust corner, Hz")
    se = s.sensors
    add("SIM_NOISE_ANG", "float", se.angle_noise_rad, 0.0, 0.5, live, "angle noise std, rad")
    add("SIM_NOISE_RATE", "float", se.rate_noise_rad_s, 0.0, 5.0, live, "rate noise std, rad/s")
    add("SIM_BIAS_R", "float", se.angle_bias_rad[0], -1.0, 1.0, live, "roll sensor bias, rad")
    add("SIM_BIAS_P", "float", se.angle_bias_rad[1], -1.0, 1.0, live, "pitch sensor bias, rad")
    add("SIM_DELAY_MS", "int", se.delay_ms, 0, 200, live, "sensor delay, ms")
    return specs


class ParamTable:
    """Parameter values by name and index, with the specs that check them."""

    def __init__(self, specs: list[ParamSpec]) -> None:
        self.specs = specs
        self._index = {sp.name: i for i, sp in enumerate(specs)}
        if len(self._index) != len(specs):
            raise ValueError("duplicate parameter names")
        self._values = [sp.default for sp in specs]

    def __len__(self) -> int:
        return len(self.specs)

    def __contains__(self, name: object) -> bool:
        return name in self._index

    def index(self, name: str) -> int:
        """Index of ``name`` (KeyError if unknown)."""
        return self._index[name]

    def spec(self, name: str) -> ParamSpec:
        """The spec of ``name`` (KeyError if unknown)."""
        return self.specs[self._index[name]]

    def __getitem__(self, name: str) -> float:
        return self._values[self._index[name]]

    def get_int(self, name: str) -> int:
        """An integer parameter's value."""
        return int(self[name])

    def value_at(self, index: int) -> float:
        """The value at ``index``."""
        return self._values[index]

    def snapshot(self) -> dict[str, float]:
        """Every value by name (a copy)."""
        return {sp.name: v for sp, v in zip(self.specs, self._values, strict=True)}

    def problem(self, name: str, value: float) -> str | None:
        """Why setting ``name`` to ``value`` is refused (unknown, type or range), or None."""
        if name not in self._index:
            return f"unknown parameter {name!r}"
        return self.spec(name).problem(f32(value))

    def set(self, name: str, value: float) -> None:
        """Store ``value`` (rounded to float32) after :meth:`problem` accepted it."""
        problem = self.problem(name, value)
        if problem is not None:
            raise ValueError(problem)
        self._values[self._index[name]] = f32(value)

    # --- persistence: "NAME VALUE" lines, the format MAVProxy and Mission Planner use ---------

    def save(self, path: Path) -> None:
        """Write every value to ``path`` atomically (temporary file, then rename)."""
        tmp = path.with_name(path.name + ".tmp")
        lines = [f"{sp.name} {v!r}\n" for sp, v in zip(self.specs, self._values, strict=True)]
        tmp.write_text("".join(lines))
        tmp.replace(path)

    def load(self, path: Path) -> None:
        """Set the values stored in ``path``; refuse the whole file on any bad line or value."""
        if not path.exists():
            return  # first run: the file is created on the first accepted PARAM_SET
        updates = parmfile.load(path)
        for name, value in updates.items():
            problem = self.problem(name, value)
            if problem is not None:
                raise ConfigError(path, name, problem)
        for name, value in updates.items():
            self.set(name, value)
