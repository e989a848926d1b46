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

The table itself (names, types, ranges, meanings) is the vehicle contract's
(:mod:`coaxgcs.contract.params`); this module gives it the SITL's boot values and holds the
values. The names below are re-exported from there for the SITL's modules.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

from coaxgcs.contract.bounds import mpc_input_bounds
from coaxgcs.contract.params import (
    AXES,
    ESO_COLS,
    ESO_MEASURED,
    ESO_ROWS,
    ESO_TUNINGS,
    INITIAL_STATES,
    MAX_NAME_LEN,
    SS_SETS,
    Group,
    Kind,
    ParamSpec,
    controller_parameters,
    eso_gain_name,
    table,
)
from coaxgcs.errors import ConfigError
from coaxgcs.params import parmfile
from coaxgcs.params.encoding import f32
from coaxgcs.sitl.config import SitlSetup
from coaxgcs.sitl.disturbance import MODES

__all__ = [
    "AXES",
    "ESO_COLS",
    "ESO_MEASURED",
    "ESO_ROWS",
    "ESO_TUNINGS",
    "INITIAL_STATES",
    "MAX_NAME_LEN",
    "SS_SETS",
    "Group",
    "Kind",
    "ParamSpec",
    "ParamTable",
    "boot_values",
    "build_specs",
    "eso_gain_name",
]


def boot_values(setup: SitlSetup, eso_gain: Iterable[Iterable[float]] | None) -> dict[str, float]:
    """Every parameter's boot value from the SITL configuration (``eso_gain`` fills
    ``ESO_L_*``; None: zeros)."""
    s, af, cc = setup.sitl, setup.airframe, setup.controller
    # The bound every flight path uses (contract.bounds), unless the SITL is told to let its
    # MPC plan beyond the airframe (the plant saturates instead).
    limits = (
        mpc_input_bounds(af, cc) if s.controller.limit_inputs_to_airframe else cc.mpc.input_limit_Nm
    )
    values: dict[str, float] = {"CTRL_REV": 0.0, "CTRL_AUTOAPPLY": 0.0, "CTRL_USE_DHAT": 1.0}
    values |= controller_parameters(
        cc,
        af.rigid_body.inertia_kg_m2,
        eso_tuning=ESO_TUNINGS.index(cc.eso.tuning),
        eso_gain=[list(row) for row in eso_gain] if eso_gain is not None else None,
        input_limit_Nm=limits,
    )
    values["CTRL_TS"] = s.controller.sample_time_s  # the SITL's on-board period
    for i, axis in enumerate(AXES):
        values[f"AF_TLIM_{axis}"] = af.actuator.torque_limit_Nm[i]
    for i in range(3):
        values[f"PWM_NEUTRAL_{i + 1}"] = af.pwm.neutral_us[i]
        values[f"PWM_US_NM_{i + 1}"] = af.pwm.us_per_Nm[i]
    values["PWM_MIN"] = af.pwm.min_us
    values["PWM_MAX"] = af.pwm.max_us
    values["FS_OFFB_TO_MS"] = s.failsafe.offboard_timeout_ms
    values["ARM_LEVEL_DEG"] = s.failsafe.arm_level_limit_deg
    st = s.streams
    values["SR_ATTITUDE"] = st.attitude_hz
    values["SR_SERVO"] = st.servo_output_raw_hz
    values["SR_ATT_TARGET"] = st.attitude_target_hz
    values["SR_SYS_STATUS"] = st.sys_status_hz
    values["SR_CTRL"] = st.controller_hz
    d = s.disturbance
    values["DIST_MODE"] = MODES.index(d.mode)
    for i, axis in enumerate(("ROLL", "PITCH", "YAW")):
        values[f"DIST_{axis}"] = d.constant_rad_s2[i]
    values["DIST_SIN_AMP"] = d.sine_amplitude_rad_s2
    values["DIST_SIN_HZ"] = d.sine_frequency_hz
    values["DIST_GUST"] = d.gust_std_rad_s2
    values["DIST_GUST_HZ"] = d.gust_bandwidth_hz
    se = s.sensors
    values["SIM_NOISE_ANG"] = se.angle_noise_rad
    values["SIM_NOISE_RATE"] = se.rate_noise_rad_s
    values["SIM_BIAS_R"] = se.angle_bias_rad[0]
    values["SIM_BIAS_P"] = se.angle_bias_rad[1]
    values["SIM_DELAY_MS"] = se.delay_ms
    return {name: f32(float(v)) for name, v in values.items()}


def build_specs(setup: SitlSetup, eso_gain: Iterable[Iterable[float]] | None) -> list[ParamSpec]:
    """Every parameter of the contract's table with its boot value from ``setup``."""
    boot = boot_values(setup, eso_gain)
    specs = table(boot)
    missing = {sp.name for sp in specs} ^ set(boot)
    if missing:  # a bug: the SITL and the contract disagree on the names
        raise ValueError(f"boot values and the contract's table differ: {sorted(missing)}")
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
