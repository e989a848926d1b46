"""External disturbances of the SITL, as scalar code cheap enough for a 1 kHz physics loop.

Every model gives an angular acceleration in rad/s² added to the rate rows (the ESO's units,
docs/paper-notes.md). ``controller.disturbance`` holds the numerical study's models as numpy
functions of time; here one call per physics step must cost well under a microsecond, so the
models are plain floats, and the band-limited gust is seeded white noise through a second-order
low-pass (two first-order stages with the pole at ``DIST_GUST_HZ``), scaled so its standard
deviation is ``DIST_GUST``: the same seed gives the same gusts, and the gust is smooth at the
physics step.

Modes (the ``DIST_MODE`` parameter):

====  ==========  ==============================================================================
 0    none        ``d = 0``
 1    paper       ``d(t) = [4 sin t, 4, 4]`` (the paper's numerical study, t from arming)
 2    constant    ``d = [DIST_ROLL, DIST_PITCH, DIST_YAW]``
 3    sinusoid    constant plus ``DIST_SIN_AMP * sin(2 pi DIST_SIN_HZ t)`` on roll
 4    fan         constant plus a band-limited gust on roll: std ``DIST_GUST``, corner
                  ``DIST_GUST_HZ`` (a fan blowing along roll, Figure 9); starts at zero
====  ==========  ==============================================================================
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass

from coaxgcs.contract.params import DISTURBANCE_MODES

MODES: tuple[str, ...] = DISTURBANCE_MODES  # the DIST_MODE values (vehicle contract)

Accel3 = tuple[float, float, float]


@dataclass(frozen=True)
class DisturbanceSpec:
    """What a disturbance is: the mode and its values (rad/s², Hz)."""

    mode: str = "none"
    constant_rad_s2: Accel3 = (0.0, 0.0, 0.0)
    sine_amplitude_rad_s2: float = 0.0
    sine_frequency_hz: float = 0.0
    gust_std_rad_s2: float = 0.0
    gust_bandwidth_hz: float = 1.0

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"disturbance mode: expected one of {MODES}, got {self.mode!r}")


class DisturbanceModel:
    """``d(t)`` for one spec; :meth:`sample` is called once per physics step, in time order."""

    def __init__(self, spec: DisturbanceSpec, dt_s: float, seed: int) -> None:
        self.spec = spec
        self.dt_s = dt_s
        self._rng = random.Random(seed)
        self._g1 = 0.0
        self._gust = 0.0
        c = spec.constant_rad_s2 if spec.mode in ("constant", "sinusoid", "fan") else (0, 0, 0)
        self._c = (float(c[0]), float(c[1]), float(c[2]))
        self.is_zero = spec.mode == "none" or (
            spec.mode == "constant" and self._c == (0.0, 0.0, 0.0)
        )
        # g1 = a g1 + b w, gust = a gust + (1 - a) g1: white noise through (1-a) / (1 - a/z)^2,
        # whose output variance is b^2 (1-a)^2 (1+a^2) / (1-a^2)^3; b makes it std^2.
        a = math.exp(-2.0 * math.pi * spec.gust_bandwidth_hz * dt_s)
        self._gust_a = a
        self._gust_b = spec.gust_std_rad_s2 * math.sqrt(
            (1.0 - a * a) ** 3 / ((1.0 - a) ** 2 * (1.0 + a * a))
        )
        self._w = 2.0 * math.pi * spec.sine_frequency_hz

    def sample(self, t_s: float) -> Accel3:
        """The disturbance held over the physics step that starts at ``t_s``."""
        mode = self.spec.mode
        cx, cy, cz = self._c
        if mode == "fan":
            a = self._gust_a
            self._g1 = a * self._g1 + self._gust_b * self._rng.gauss(0.0, 1.0)
            self._gust = a * self._gust + (1.0 - a) * self._g1
            return (cx + self._gust, cy, cz)
        if mode == "sinusoid":
            return (cx + self.spec.sine_amplitude_rad_s2 * math.sin(self._w * t_s), cy, cz)
        if mode == "paper":
            return (4.0 * math.sin(t_s), 4.0, 4.0)
        return (cx, cy, cz)
