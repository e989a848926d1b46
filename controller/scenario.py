"""A closed-loop simulation scenario as a frozen dataclass (what ``configs/scenarios/*.toml`` hold).

Pure values with range checks: reading a file is :func:`coaxgcs.config.load_scenario`'s job, and
running one is :func:`controller.sim.run_scenario`'s.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from controller.disturbance import (
    BandLimitedGust,
    ConstantDisturbance,
    Disturbance,
    SineDisturbance,
    SumDisturbance,
)
from controller.params import Airframe, ControllerConfig, InvalidParameter, Vec3, Vec6

ControllerName = Literal["proposed", "model_based_mpc", "eso_ltv_mpc", "smc"]
CONTROLLER_NAMES: tuple[ControllerName, ...] = ("proposed", "model_based_mpc", "eso_ltv_mpc", "smc")


def _require(ok: bool, name: str, problem: str) -> None:
    if not ok:
        raise InvalidParameter(name, problem)


def _finite(values: tuple[float, ...], name: str) -> None:
    _require(all(math.isfinite(v) for v in values), name, f"expected finite numbers, got {values}")


@dataclass(frozen=True)
class MeasurementSpec:
    """What the controllers see: noise (standard deviations) and a delay, seeded.

    ``noise_std_rad`` on the angles, ``noise_std_rad_s`` on the body rates (white Gaussian, one
    draw per sample from ``seed``); ``delay_s`` delays every measurement (linearly interpolated
    between integration steps). The default is the exact state, as in the paper.
    """

    noise_std_rad: Vec3 = (0.0, 0.0, 0.0)
    noise_std_rad_s: Vec3 = (0.0, 0.0, 0.0)
    delay_s: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("noise_std_rad", "noise_std_rad_s"):
            values = getattr(self, name)
            _require(
                all(math.isfinite(v) and v >= 0 for v in values),
                name,
                f"expected non-negative numbers, got {values}",
            )
        _require(
            math.isfinite(self.delay_s) and 0.0 <= self.delay_s <= 1.0,
            "delay_s",
            f"expected a delay in [0, 1] s, got {self.delay_s}",
        )
        _require(self.seed >= 0, "seed", f"expected a non-negative integer, got {self.seed}")


@dataclass(frozen=True)
class DisturbanceSpec:
    """``d(t) = constant + sine_amplitude * sin(sine_freq_rad_s * t + sine_phase_rad) + gust``.

    ``units``: "rad_s2" (an angular acceleration added to the rate rows; the default reading of
    the paper's ``d(t)``) or "N_m" (a torque, divided by J). The gust is band-limited noise with
    standard deviation ``gust_std`` per axis, flat up to ``gust_bandwidth_rad_s``, drawn from
    ``gust_seed`` (:class:`controller.disturbance.BandLimitedGust`).
    """

    units: Literal["rad_s2", "N_m"] = "rad_s2"
    constant: Vec3 = (0.0, 0.0, 0.0)
    sine_amplitude: Vec3 = (0.0, 0.0, 0.0)
    sine_freq_rad_s: Vec3 = (1.0, 1.0, 1.0)
    sine_phase_rad: Vec3 = (0.0, 0.0, 0.0)
    gust_std: Vec3 = (0.0, 0.0, 0.0)
    gust_bandwidth_rad_s: float = 5.0
    gust_seed: int = 0

    def __post_init__(self) -> None:
        _finite(self.constant, "constant")
        _finite(self.sine_amplitude, "sine_amplitude")
        _finite(self.sine_phase_rad, "sine_phase_rad")
        _require(
            all(math.isfinite(v) and v >= 0 for v in self.sine_freq_rad_s),
            "sine_freq_rad_s",
            f"expected non-negative numbers, got {self.sine_freq_rad_s}",
        )
        _require(
            all(math.isfinite(v) and v >= 0 for v in self.gust_std),
            "gust_std",
            f"expected non-negative numbers, got {self.gust_std}",
        )
        _require(
            math.isfinite(self.gust_bandwidth_rad_s) and self.gust_bandwidth_rad_s > 0,
            "gust_bandwidth_rad_s",
            f"expected a positive number, got {self.gust_bandwidth_rad_s}",
        )

    def build(self) -> Disturbance:
        """The disturbance signal this table describes."""
        parts: list[Disturbance] = [ConstantDisturbance(np.array(self.constant), self.units)]
        if any(a != 0 for a in self.sine_amplitude):
            parts.append(
                SineDisturbance(
                    np.array(self.sine_amplitude),
                    np.array(self.sine_freq_rad_s),
                    np.array(self.sine_phase_rad),
                    self.units,
                )
            )
        if any(s > 0 for s in self.gust_std):
            parts.append(
                BandLimitedGust(
                    np.array(self.gust_std),
                    self.gust_bandwidth_rad_s,
                    self.gust_seed,
                    units=self.units,
                )
            )
        return SumDisturbance(tuple(parts), self.units)

    def oscillation_frequency_rad_s(self) -> float:
        """The frequency at which the oscillation amplitude is fitted: the strongest sine's.

        0.0 when no axis has a sinusoidal component (the metric then falls back; see
        :func:`controller.metrics.oscillation_amplitude`). Every axis uses the same frequency
        because the coupled plant and the coupled ESO carry a sine on one axis into the others.
        """
        amps = [
            abs(a) if f > 0 else 0.0
            for a, f in zip(self.sine_amplitude, self.sine_freq_rad_s, strict=True)
        ]
        if max(amps) == 0.0:
            return 0.0
        return float(self.sine_freq_rad_s[int(np.argmax(amps))])

    def oscillation_frequencies_rad_s(self) -> tuple[float, ...]:
        """Every sine frequency of the disturbance (the axes with a non-zero amplitude), sorted.

        What each axis's oscillation amplitude is fitted at: a campaign draws a frequency per
        axis, and a fit at the strongest sine's alone misses the other axes' own sines.
        """
        return tuple(
            sorted(
                {
                    float(f)
                    for a, f in zip(self.sine_amplitude, self.sine_freq_rad_s, strict=True)
                    if a != 0.0 and f > 0.0
                }
            )
        )


@dataclass(frozen=True)
class Scenario:
    """One numerical experiment: a plant, a reference step, a disturbance and the controllers.

    ``dt_s`` is the sample period of every controller (it replaces ``controller.sample_time_s``)
    and the hold period of the plant input; the plant is integrated with ``substeps`` RK4 steps
    per sample. Every controller, and the plant's input saturation, uses the bounds
    ``controller.mpc.input_limit_Nm`` ("same input bounds", Section 4.1). ``measurement`` adds
    noise and delay to what the controllers see; ``plant_inertia_scale`` makes the plant's
    inertia differ from the one the controllers are built with.
    """

    name: str = "scenario"
    description: str = ""
    dt_s: float = 0.05
    duration_s: float = 10.0
    substeps: int = 10
    x0: Vec6 = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    reference_rad: Vec3 = (0.5, 0.2, 0.4)
    controllers: tuple[ControllerName, ...] = ("proposed",)
    disturbance: DisturbanceSpec = field(default_factory=DisturbanceSpec)
    measurement: MeasurementSpec = field(default_factory=MeasurementSpec)
    #: The plant's inertia is the airframe's times this, per axis; the controllers keep the
    #: airframe's (a model mismatch).
    plant_inertia_scale: Vec3 = (1.0, 1.0, 1.0)
    airframe: Airframe = field(default_factory=Airframe)
    controller: ControllerConfig = field(default_factory=ControllerConfig)

    def __post_init__(self) -> None:
        _require(
            math.isfinite(self.dt_s) and 1e-4 <= self.dt_s <= 1.0,
            "dt_s",
            f"expected a period in [0.0001, 1] s, got {self.dt_s}",
        )
        _require(
            math.isfinite(self.duration_s) and self.dt_s <= self.duration_s <= 3600.0,
            "duration_s",
            f"expected a duration in [dt_s, 3600] s, got {self.duration_s}",
        )
        _require(1 <= self.substeps <= 1000, "substeps", f"expected 1..1000, got {self.substeps}")
        _finite(self.x0, "x0")
        _require(
            abs(self.x0[1]) < math.pi / 2 - 0.1,
            "x0",
            f"expected |theta| < pi/2 - 0.1 (Euler singularity), got {self.x0[1]}",
        )
        _finite(self.reference_rad, "reference_rad")
        _require(
            all(math.isfinite(v) and 0.05 <= v <= 20.0 for v in self.plant_inertia_scale),
            "plant_inertia_scale",
            f"expected factors in [0.05, 20], got {self.plant_inertia_scale}",
        )
        _require(len(self.controllers) > 0, "controllers", "expected at least one controller")
        _require(
            len(set(self.controllers)) == len(self.controllers),
            "controllers",
            f"expected each controller once, got {list(self.controllers)}",
        )
        if self.controller.sample_time_s != self.dt_s:
            object.__setattr__(
                self, "controller", dataclasses.replace(self.controller, sample_time_s=self.dt_s)
            )
