"""``configs/sitl.toml`` as frozen dataclasses: what the simulated vehicle starts with.

Most of these values are only the boot defaults of vehicle parameters (see
:mod:`coaxgcs.sitl.params`); a ground station changes them with PARAM_SET. Physics settings
(step, actuator dynamics) and the plant's true inertia are not parameters: a real airframe does
not change when a parameter does.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from coaxgcs.config import CONFIG_DIR, load, load_airframe, load_controller
from controller.params import Airframe, ControllerConfig, InvalidParameter

Vec3 = tuple[float, float, float]

DisturbanceMode = Literal["none", "paper", "constant", "sinusoid", "fan"]


def _check(ok: bool, name: str, problem: str) -> None:
    if not ok:
        raise InvalidParameter(name, problem)


def _finite(values: tuple[float, ...]) -> bool:
    return all(math.isfinite(v) for v in values)


@dataclass(frozen=True)
class VehicleSettings:
    """MAVLink identity of the simulated vehicle."""

    sysid: int = 1
    compid: int = 1

    def __post_init__(self) -> None:
        _check(1 <= self.sysid <= 255, "sysid", f"expected 1..255, got {self.sysid}")
        _check(1 <= self.compid <= 255, "compid", f"expected 1..255, got {self.compid}")


@dataclass(frozen=True)
class PlantSettings:
    """The physics loop."""

    physics_rate_hz: int = 1000
    #: Multiplies the airframe inertia for the plant only: a model mismatch the ESO must absorb.
    inertia_scale: Vec3 = (1.0, 1.0, 1.0)
    #: The plant's true servo time constant (s), when it differs from the airframe file's
    #: ``[actuator] time_constant_s`` (None: the file's). A known truth for ``coaxgcs sysid``.
    actuator_time_constant_s: float | None = None

    def __post_init__(self) -> None:
        _check(
            1000 <= self.physics_rate_hz <= 10000,
            "physics_rate_hz",
            f"expected 1000..10000 (1 kHz or finer), got {self.physics_rate_hz}",
        )
        _check(
            _finite(self.inertia_scale) and all(0.1 <= v <= 10 for v in self.inertia_scale),
            "inertia_scale",
            f"expected numbers in [0.1, 10], got {self.inertia_scale}",
        )
        tc = self.actuator_time_constant_s
        _check(
            tc is None or (math.isfinite(tc) and 0 <= tc <= 0.5),
            "actuator_time_constant_s",
            f"expected 0..0.5 s, got {tc}",
        )


@dataclass(frozen=True)
class SensorSettings:
    """Attitude and rate sensors: white noise (1 sigma), constant bias and a transport delay."""

    angle_noise_rad: float = 0.0005
    rate_noise_rad_s: float = 0.002
    angle_bias_rad: Vec3 = (0.0, 0.0, 0.0)
    rate_bias_rad_s: Vec3 = (0.0, 0.0, 0.0)
    delay_ms: int = 0

    def __post_init__(self) -> None:
        _check(
            math.isfinite(self.angle_noise_rad) and 0 <= self.angle_noise_rad <= 0.5,
            "angle_noise_rad",
            f"expected 0..0.5, got {self.angle_noise_rad}",
        )
        _check(
            math.isfinite(self.rate_noise_rad_s) and 0 <= self.rate_noise_rad_s <= 5,
            "rate_noise_rad_s",
            f"expected 0..5, got {self.rate_noise_rad_s}",
        )
        _check(_finite(self.angle_bias_rad), "angle_bias_rad", "expected finite numbers")
        _check(_finite(self.rate_bias_rad_s), "rate_bias_rad_s", "expected finite numbers")
        _check(0 <= self.delay_ms <= 200, "delay_ms", f"expected 0..200, got {self.delay_ms}")


@dataclass(frozen=True)
class DisturbanceSettings:
    """Boot values of the DIST_* parameters; accelerations in rad/s² on the rate rows."""

    mode: DisturbanceMode = "none"
    constant_rad_s2: Vec3 = (0.0, 0.0, 0.0)
    sine_amplitude_rad_s2: float = 2.0
    sine_frequency_hz: float = 0.5
    gust_std_rad_s2: float = 1.0
    gust_bandwidth_hz: float = 2.0

    def __post_init__(self) -> None:
        _check(_finite(self.constant_rad_s2), "constant_rad_s2", "expected finite numbers")
        _check(
            math.isfinite(self.sine_amplitude_rad_s2),
            "sine_amplitude_rad_s2",
            "expected a finite number",
        )
        _check(
            math.isfinite(self.sine_frequency_hz) and self.sine_frequency_hz >= 0,
            "sine_frequency_hz",
            "expected a non-negative number",
        )
        _check(
            math.isfinite(self.gust_std_rad_s2) and self.gust_std_rad_s2 >= 0,
            "gust_std_rad_s2",
            "expected a non-negative number",
        )
        _check(
            math.isfinite(self.gust_bandwidth_hz) and self.gust_bandwidth_hz > 0,
            "gust_bandwidth_hz",
            "expected a positive number",
        )


@dataclass(frozen=True)
class OnboardControllerSettings:
    """Where the on-board ESO+MPC takes its boot parameters from."""

    #: The controller TOML, relative to the SITL config file's folder.
    config: str = "controller.toml"
    #: The on-board sample period (overrides the controller file's): 0.01 s is 100 Hz.
    sample_time_s: float = 0.01
    #: Clip the MPC's input bounds to the airframe's torque limits at boot.
    limit_inputs_to_airframe: bool = True

    def __post_init__(self) -> None:
        _check(
            math.isfinite(self.sample_time_s) and 0.002 <= self.sample_time_s <= 0.1,
            "sample_time_s",
            f"expected 0.002..0.1 s, got {self.sample_time_s}",
        )


@dataclass(frozen=True)
class FailsafeSettings:
    """Boot values of the failsafe and pre-arm parameters."""

    offboard_timeout_ms: int = 100
    arm_level_limit_deg: float = 5.0

    def __post_init__(self) -> None:
        _check(
            10 <= self.offboard_timeout_ms <= 5000,
            "offboard_timeout_ms",
            f"expected 10..5000, got {self.offboard_timeout_ms}",
        )
        _check(
            math.isfinite(self.arm_level_limit_deg) and 0.5 <= self.arm_level_limit_deg <= 90,
            "arm_level_limit_deg",
            f"expected 0.5..90, got {self.arm_level_limit_deg}",
        )


@dataclass(frozen=True)
class StreamSettings:
    """Boot rates of the telemetry streams in Hz (0 = off); HEARTBEAT is always 1 Hz."""

    attitude_hz: float = 100.0
    servo_output_raw_hz: float = 50.0
    attitude_target_hz: float = 50.0
    sys_status_hz: float = 2.0
    controller_hz: float = 50.0

    def __post_init__(self) -> None:
        for name in (
            "attitude_hz",
            "servo_output_raw_hz",
            "attitude_target_hz",
            "sys_status_hz",
            "controller_hz",
        ):
            v = getattr(self, name)
            _check(math.isfinite(v) and 0 <= v <= 500, name, f"expected 0..500 Hz, got {v}")


@dataclass(frozen=True)
class SitlConfig:
    """Everything ``configs/sitl.toml`` holds."""

    #: The airframe TOML, relative to the SITL config file's folder.
    airframe: str = "airframe.toml"
    vehicle: VehicleSettings = field(default_factory=VehicleSettings)
    plant: PlantSettings = field(default_factory=PlantSettings)
    sensors: SensorSettings = field(default_factory=SensorSettings)
    disturbance: DisturbanceSettings = field(default_factory=DisturbanceSettings)
    controller: OnboardControllerSettings = field(default_factory=OnboardControllerSettings)
    failsafe: FailsafeSettings = field(default_factory=FailsafeSettings)
    streams: StreamSettings = field(default_factory=StreamSettings)


@dataclass(frozen=True)
class SitlSetup:
    """The SITL config with the airframe and controller files it names, all loaded."""

    sitl: SitlConfig
    airframe: Airframe
    controller: ControllerConfig


DEFAULT_SITL_CONFIG = CONFIG_DIR / "sitl.toml"


def plant_truth(airframe: Airframe, plant: PlantSettings) -> Airframe:
    """The airframe with ``[plant] actuator_time_constant_s`` as its servo lag, when given.

    Only the simulated plant reads the servo lag (no controller models it), so the SITL's
    airframe carries the true value; the inertia scale is applied where the plant is built.
    """
    tc = plant.actuator_time_constant_s
    if tc is None:
        return airframe
    return dataclasses.replace(
        airframe, actuator=dataclasses.replace(airframe.actuator, time_constant_s=tc)
    )


def load_sitl(path: Path | str | None = None) -> SitlSetup:
    """Load ``sitl.toml`` (default ``configs/sitl.toml``) and the files it refers to.

    Raises :class:`coaxgcs.errors.ConfigError` naming the file and key of any bad value.
    """
    if path is None:
        sitl = (
            SitlConfig()
            if not DEFAULT_SITL_CONFIG.exists()
            else load(SitlConfig, DEFAULT_SITL_CONFIG)
        )
        base = CONFIG_DIR
    else:
        sitl = load(SitlConfig, path)
        base = Path(path).resolve().parent
    airframe = plant_truth(load_airframe(base / sitl.airframe), sitl.plant)
    controller = load_controller(base / sitl.controller.config)
    return SitlSetup(sitl=sitl, airframe=airframe, controller=controller)
