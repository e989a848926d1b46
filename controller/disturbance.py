"""External disturbances for the closed-loop simulator, as pure functions of time.

A :class:`Disturbance` maps a time ``t`` (s) to a 3-vector in its own ``units``: an angular
acceleration in rad/s² added to the rate rows (``"rad_s2"``, the ESO's own units and the default
reading of the paper's ``d(t)``) or a torque in N·m (``"N_m"``, divided by J before it reaches the
rate rows; see :func:`controller.model.disturbance_to_acceleration`).

Every model here is deterministic: the band-limited gust draws its random frequencies and
phases once, from its seed, and is then a smooth function of ``t``, so RK4 stages, substeps and
re-runs all see the same signal.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from controller.model import DisturbanceUnits

FloatArray = NDArray[np.float64]


class Disturbance(Protocol):
    """A disturbance signal ``d(t)`` (3,) in ``units``."""

    @property
    def units(self) -> DisturbanceUnits:
        """ "rad_s2" or "N_m"."""
        ...

    def __call__(self, t: float) -> FloatArray:
        """The disturbance at time ``t`` in seconds."""
        ...


def _vec3(values: object, name: str) -> FloatArray:
    arr = np.asarray(values, dtype=float)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: expected 3 finite numbers, got {values!r}")
    return arr


@dataclass(frozen=True)
class ConstantDisturbance:
    """``d(t) = value``."""

    value: FloatArray
    units: DisturbanceUnits = "rad_s2"

    def __post_init__(self) -> None:
        object.__setattr__(self, "value", _vec3(self.value, "value"))

    def __call__(self, t: float) -> FloatArray:
        return self.value.copy()

    def sample(self, times: FloatArray) -> FloatArray:
        """The signal at every instant of ``times`` (M,): (M, 3)."""
        return np.tile(self.value, (np.asarray(times).shape[0], 1))


@dataclass(frozen=True)
class SineDisturbance:
    """Per axis ``d_i(t) = amplitude_i * sin(freq_i * t + phase_i)``."""

    amplitude: FloatArray
    freq_rad_s: FloatArray
    phase_rad: FloatArray = field(default_factory=lambda: np.zeros(3))
    units: DisturbanceUnits = "rad_s2"

    def __post_init__(self) -> None:
        object.__setattr__(self, "amplitude", _vec3(self.amplitude, "amplitude"))
        object.__setattr__(self, "freq_rad_s", _vec3(self.freq_rad_s, "freq_rad_s"))
        object.__setattr__(self, "phase_rad", _vec3(self.phase_rad, "phase_rad"))

    def __call__(self, t: float) -> FloatArray:
        out: FloatArray = self.amplitude * np.sin(self.freq_rad_s * t + self.phase_rad)
        return out

    def sample(self, times: FloatArray) -> FloatArray:
        """The signal at every instant of ``times`` (M,): (M, 3)."""
        tt = np.asarray(times, dtype=float)[:, None]
        out: FloatArray = self.amplitude * np.sin(self.freq_rad_s * tt + self.phase_rad)
        return out


@dataclass(frozen=True)
class BandLimitedGust:
    """Zero-mean band-limited noise per axis, reproducible from ``seed``.

    A sum of ``n_components`` sinusoids per axis with frequencies drawn uniformly in
    ``(0, bandwidth_rad_s]`` and uniform random phases; each amplitude is ``std * sqrt(2 / n)`` so
    that the signal's standard deviation over a long window is ``std_i``. The spectrum is flat
    within the band and empty outside it, and the signal is smooth, unlike sampled white noise.
    """

    std: FloatArray
    bandwidth_rad_s: float
    seed: int = 0
    n_components: int = 32
    units: DisturbanceUnits = "rad_s2"
    _freq: FloatArray = field(init=False, repr=False)
    _phase: FloatArray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "std", _vec3(self.std, "std"))
        if np.any(self.std < 0):
            raise ValueError(f"std: expected non-negative numbers, got {self.std}")
        if not (math.isfinite(self.bandwidth_rad_s) and self.bandwidth_rad_s > 0):
            raise ValueError(
                f"bandwidth_rad_s: expected a positive number, got {self.bandwidth_rad_s}"
            )
        if self.n_components < 1:
            raise ValueError(f"n_components: expected >= 1, got {self.n_components}")
        rng = np.random.default_rng(self.seed)
        freq = rng.uniform(0.0, self.bandwidth_rad_s, size=(3, self.n_components))
        # uniform(0, b) may return 0 exactly; a zero frequency would add a constant, not a gust
        freq = np.where(freq == 0.0, self.bandwidth_rad_s, freq)
        object.__setattr__(self, "_freq", freq)
        object.__setattr__(
            self, "_phase", rng.uniform(0.0, 2.0 * math.pi, size=(3, self.n_components))
        )

    def __call__(self, t: float) -> FloatArray:
        amp = self.std * math.sqrt(2.0 / self.n_components)
        out: FloatArray = amp * np.sin(self._freq * t + self._phase).sum(axis=1)
        return out

    def sample(self, times: FloatArray) -> FloatArray:
        """The signal at every instant of ``times`` (M,): (M, 3)."""
        tt = np.asarray(times, dtype=float)
        amp = self.std * math.sqrt(2.0 / self.n_components)
        out = np.empty((tt.shape[0], 3))
        for i in range(3):  # (M, n) per axis keeps the temporary small
            out[:, i] = np.sin(np.outer(tt, self._freq[i]) + self._phase[i]).sum(axis=1)
        result: FloatArray = out * amp
        return result


@dataclass(frozen=True)
class SumDisturbance:
    """The sum of disturbances that share one unit."""

    parts: tuple[Disturbance, ...]
    units: DisturbanceUnits = "rad_s2"

    def __post_init__(self) -> None:
        for part in self.parts:
            if part.units != self.units:
                raise ValueError(
                    f"units: every part must be in {self.units!r}, one is in {part.units!r}"
                )

    def __call__(self, t: float) -> FloatArray:
        total = np.zeros(3)
        for part in self.parts:
            total += part(t)
        return total

    def sample(self, times: FloatArray) -> FloatArray:
        """The signal at every instant of ``times`` (M,): (M, 3)."""
        total = np.zeros((np.asarray(times).shape[0], 3))
        for part in self.parts:
            total += sample_disturbance(part, times)
        return total


def sample_disturbance(dist: Disturbance, times: FloatArray) -> FloatArray:
    """``dist`` at every instant of ``times`` (M,) as (M, 3), in the disturbance's units.

    Uses the signal's vectorized ``sample`` when it has one (every model here does), else calls
    it once per instant.
    """
    vectorized = getattr(dist, "sample", None)
    if vectorized is not None:
        return np.asarray(vectorized(times), dtype=float)
    return np.array([dist(float(t)) for t in np.asarray(times, dtype=float)]).reshape(-1, 3)


def paper_disturbance(units: DisturbanceUnits = "rad_s2") -> SumDisturbance:
    """Section 4.1's ``d(t) = [4 sin t, 4, 4]``, in rad/s² by default (docs/paper-notes.md)."""
    return SumDisturbance(
        (
            ConstantDisturbance(np.array([0.0, 4.0, 4.0]), units),
            SineDisturbance(np.array([4.0, 0.0, 0.0]), np.array([1.0, 1.0, 1.0]), units=units),
        ),
        units,
    )


def no_disturbance(units: DisturbanceUnits = "rad_s2") -> ConstantDisturbance:
    """``d(t) = 0``."""
    return ConstantDisturbance(np.zeros(3), units)
