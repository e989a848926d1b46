"""Step cards: what a flight test flies, as frozen dataclasses read from ``configs/cards/*.toml``.

A card lists, per axis, a sequence of reference segments (hold, step, ramp, doublet, 3-2-1-1,
chirp), the rate at which references go to the vehicle, the abort limits, the mode (off-board:
the ground station closes the loop; on-board: the vehicle does) and an optional disturbance the
SITL is asked to apply. Angles carry their unit in the key name (``angle_deg`` or
``angle_rad``); exactly one of the two is given where an angle is needed.

Everything is checked when the card is loaded (:func:`load_card`), including what only the
whole timeline shows (a tracking-error limit smaller than a step in the card would abort every
run), so a bad card is refused before anything flies.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Literal

# Axis, AXES and SegmentKind live with the timeline (it imports this module for types only).
from coaxgcs.session.timeline import AXES, Axis, SegmentKind, StepSequence
from controller.params import InvalidParameter

Mode = Literal["offboard", "onboard"]

#: Upper bounds (README, ``card show``): no flight-test segment lasts an hour, no settle ten
#: minutes; beyond them a typo (``duration_s = 1e300``) would hold a vehicle armed for ever.
MAX_SEGMENT_S = 3600.0
MAX_SETTLE_S = 600.0

#: Segment kinds that need a new level (``angle_*``) and those that need an ``amplitude_*``.
_LEVEL_KINDS = ("step", "ramp")
_AMPLITUDE_KINDS = ("doublet", "3-2-1-1", "chirp")


def _require(ok: bool, name: str, problem: str) -> None:
    if not ok:
        raise InvalidParameter(name, problem)


def require_positive_fields(instance: Any) -> None:
    """Raise :class:`InvalidParameter` for the first field of the dataclass ``instance`` that is
    not a finite number > 0 (for settings blocks whose fields are all limits or timeouts)."""
    for f in fields(instance):
        value = getattr(instance, f.name)
        _require(math.isfinite(value) and value > 0, f.name, f"expected > 0, got {value}")


def _finite(value: float | None) -> bool:
    return value is None or math.isfinite(value)


def _one_of(deg: float | None, rad: float | None) -> float | None:
    """The angle in rad from whichever of the two unit-named keys was given."""
    if deg is not None:
        return math.radians(deg)
    return rad


@dataclass(frozen=True)
class Segment:
    """One piece of an axis's reference, starting from the level the previous one left.

    - ``hold``: keep the current level for ``duration_s``.
    - ``step``: jump to ``angle_*`` and hold it; ``ramp``: go there linearly over ``duration_s``.
    - ``doublet``: ``+amplitude`` for the first half, ``-amplitude`` for the second, around the
      current level, then back to it.
    - ``3-2-1-1``: ``+a, -a, +a, -a`` for 3, 2, 1 and 1 sevenths of ``duration_s``.
    - ``chirp``: ``amplitude * sin`` with a frequency swept linearly from
      ``start_frequency_hz`` to ``end_frequency_hz``, around the current level.
    """

    kind: SegmentKind | None = None
    duration_s: float = 0.0
    angle_deg: float | None = None
    angle_rad: float | None = None
    amplitude_deg: float | None = None
    amplitude_rad: float | None = None
    start_frequency_hz: float | None = None
    end_frequency_hz: float | None = None

    def __post_init__(self) -> None:
        _require(
            self.kind is not None,
            "kind",
            "expected one of 'hold', 'step', 'ramp', 'doublet', '3-2-1-1', 'chirp'",
        )
        _require(
            math.isfinite(self.duration_s) and 0 < self.duration_s <= MAX_SEGMENT_S,
            "duration_s",
            f"expected a positive duration in s up to {MAX_SEGMENT_S:g}, got {self.duration_s}",
        )
        for name in ("angle_deg", "angle_rad", "amplitude_deg", "amplitude_rad"):
            _require(_finite(getattr(self, name)), name, "expected a finite number")
        has_angle = self.angle_deg is not None or self.angle_rad is not None
        has_amplitude = self.amplitude_deg is not None or self.amplitude_rad is not None
        _require(
            self.angle_deg is None or self.angle_rad is None,
            "angle_deg",
            "give the angle once, either angle_deg or angle_rad",
        )
        _require(
            self.amplitude_deg is None or self.amplitude_rad is None,
            "amplitude_deg",
            "give the amplitude once, either amplitude_deg or amplitude_rad",
        )
        if self.kind in _LEVEL_KINDS:
            _require(has_angle, "angle_deg", f"a {self.kind} needs angle_deg or angle_rad")
        else:
            _require(not has_angle, "angle_deg", f"a {self.kind} takes no angle")
        if self.kind in _AMPLITUDE_KINDS:
            _require(
                has_amplitude,
                "amplitude_deg",
                f"a {self.kind} needs amplitude_deg or amplitude_rad",
            )
        else:
            _require(not has_amplitude, "amplitude_deg", f"a {self.kind} takes no amplitude")
        has_freq = self.start_frequency_hz is not None or self.end_frequency_hz is not None
        if self.kind == "chirp":
            for name in ("start_frequency_hz", "end_frequency_hz"):
                value = getattr(self, name)
                _require(
                    value is not None and math.isfinite(value) and value > 0,
                    name,
                    f"a chirp needs a positive {name}, got {value}",
                )
        else:
            _require(not has_freq, "start_frequency_hz", f"a {self.kind} takes no frequencies")

    @property
    def angle(self) -> float | None:
        """The new level in rad (step, ramp), else None."""
        return _one_of(self.angle_deg, self.angle_rad)

    @property
    def amplitude(self) -> float | None:
        """The amplitude in rad (doublet, 3-2-1-1, chirp), else None."""
        return _one_of(self.amplitude_deg, self.amplitude_rad)


@dataclass(frozen=True)
class AbortLimits:
    """Any of these ends the run into the vehicle's safe state (checked on every sample)."""

    max_abs_roll_deg: float = 30.0
    max_abs_pitch_deg: float = 30.0
    #: Largest |p|, |q| or |r|.
    max_abs_rate_deg_s: float = 300.0
    #: Largest |reference - angle| on any axis the card moves.
    max_tracking_error_deg: float = 25.0
    #: Longest time without telemetry before the link counts as lost.
    max_link_silence_s: float = 0.5

    def __post_init__(self) -> None:
        require_positive_fields(self)
        _require(
            self.max_abs_roll_deg <= 90 and self.max_abs_pitch_deg <= 90,
            "max_abs_roll_deg",
            "expected at most 90 deg (Euler angles are singular at 90 deg pitch)",
        )
        for name, top, unit in _LIMIT_BOUNDS:
            value = getattr(self, name)
            _require(value <= top, name, f"expected at most {top:g} {unit}, got {value:g}")

    def defaulted(self) -> tuple[str, ...]:
        """The limits that hold their default value (a card without ``[limits]``: all)."""
        default = AbortLimits()
        return tuple(
            f.name for f in fields(self) if getattr(self, f.name) == getattr(default, f.name)
        )

    def describe(self) -> str:
        """One line: every limit, and which of them are the defaults."""
        text = (
            f"|roll| < {self.max_abs_roll_deg:g} deg, |pitch| < {self.max_abs_pitch_deg:g} deg, "
            f"|rate| < {self.max_abs_rate_deg_s:g} deg/s, tracking error < "
            f"{self.max_tracking_error_deg:g} deg, link silence < {self.max_link_silence_s:g} s"
        )
        defaulted = self.defaulted()
        if len(defaulted) == len(fields(self)):
            return f"{text} (all defaults: the card sets no [limits])"
        if defaulted:
            return f"{text} (defaults: {', '.join(defaulted)})"
        return text


#: Upper bounds of the limits besides the 90 deg of the angles (README, ``card show``): a limit
#: beyond them never trips, which is no limit at all.
_LIMIT_BOUNDS = (
    ("max_abs_rate_deg_s", 2000.0, "deg/s"),
    ("max_tracking_error_deg", 180.0, "deg"),
    ("max_link_silence_s", 10.0, "s"),
)


@dataclass(frozen=True)
class DisturbanceRequest:
    """What the SITL is asked to apply during the card (a real vehicle is not asked).

    Angular accelerations in rad/s² on the rate rows, the SITL's (and the ESO's) units; divide
    a torque by the inertia to get one. ``fan``: ``constant_rad_s2`` plus a band-limited gust
    on roll (std ``gust_std_rad_s2``, corner ``gust_bandwidth_hz``), as the paper's electric fan
    blowing along roll; ``constant``: the constant part only; ``none``: nothing asked.
    """

    kind: Literal["none", "fan", "constant"] = "none"
    constant_rad_s2: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gust_std_rad_s2: float = 0.0
    gust_bandwidth_hz: float = 1.0

    def __post_init__(self) -> None:
        _require(
            all(math.isfinite(v) and abs(v) <= 100 for v in self.constant_rad_s2),
            "constant_rad_s2",
            f"expected finite values within ±100 rad/s², got {self.constant_rad_s2}",
        )
        _require(
            math.isfinite(self.gust_std_rad_s2) and 0 <= self.gust_std_rad_s2 <= 100,
            "gust_std_rad_s2",
            f"expected 0..100 rad/s², got {self.gust_std_rad_s2}",
        )
        _require(
            math.isfinite(self.gust_bandwidth_hz) and 0.01 <= self.gust_bandwidth_hz <= 50,
            "gust_bandwidth_hz",
            f"expected 0.01..50 Hz, got {self.gust_bandwidth_hz}",
        )
        _require(
            self.kind == "fan" or self.gust_std_rad_s2 == 0,
            "gust_std_rad_s2",
            f"only a fan has gusts (kind is {self.kind!r})",
        )


@dataclass(frozen=True)
class StepCard:
    """A whole flight test. Time 0 is the moment the vehicle reports armed.

    From 0 to ``settle_s`` the reference is level and the loop is closed (the "hover" of
    Figure 9); at ``settle_s`` every attitude must be within ``settle_tolerance_deg`` of level
    or the run aborts; then the segments run, each axis starting at ``settle_s``.
    """

    name: str = ""
    description: str = ""
    mode: Mode = "offboard"
    #: On-board: the SET_ATTITUDE_TARGET rate. Off-board the loop evaluates the reference at
    #: each sample instead; this rate then only bounds a chirp's frequency (below half of it).
    reference_rate_hz: float = 50.0
    #: ATTITUDE rate asked of the vehicle (MAV_CMD_SET_MESSAGE_INTERVAL).
    telemetry_rate_hz: float = 100.0
    #: Achieved telemetry rate must reach this share of the asked one in preflight.
    min_rate_share: float = 0.9
    settle_s: float = 2.0
    settle_tolerance_deg: float = 5.0
    #: "disarm": level on-board hold, then disarm (SITL, bench). "hold": stay armed in hold.
    on_abort: Literal["disarm", "hold"] = "disarm"
    #: Autopilots that fly (ArduPilot): climb to this height above home before time 0 (m).
    takeoff_altitude_m: float = 2.0
    limits: AbortLimits = field(default_factory=AbortLimits)
    disturbance: DisturbanceRequest = field(default_factory=DisturbanceRequest)
    roll: tuple[Segment, ...] = ()
    pitch: tuple[Segment, ...] = ()
    yaw: tuple[Segment, ...] = ()

    def __post_init__(self) -> None:
        _require(bool(self.name.strip()), "name", "expected a non-empty name")
        for name in ("reference_rate_hz", "telemetry_rate_hz"):
            value = getattr(self, name)
            _require(
                math.isfinite(value) and 0 < value <= 1000, name, f"expected (0, 1000], got {value}"
            )
        _require(
            0 < self.min_rate_share <= 1,
            "min_rate_share",
            f"expected (0, 1], got {self.min_rate_share}",
        )
        _require(
            math.isfinite(self.settle_s) and 0 <= self.settle_s <= MAX_SETTLE_S,
            "settle_s",
            f"expected 0..{MAX_SETTLE_S:g} s, got {self.settle_s}",
        )
        _require(
            math.isfinite(self.settle_tolerance_deg) and 0 < self.settle_tolerance_deg <= 45,
            "settle_tolerance_deg",
            f"expected (0, 45] deg, got {self.settle_tolerance_deg}",
        )
        _require(
            math.isfinite(self.takeoff_altitude_m) and 0.5 <= self.takeoff_altitude_m <= 50,
            "takeoff_altitude_m",
            f"expected 0.5..50 m, got {self.takeoff_altitude_m}",
        )
        _require(
            bool(self.roll or self.pitch or self.yaw),
            "roll",
            "expected at least one segment (roll, pitch or yaw)",
        )
        self._check_timeline()

    def segments(self, axis: Axis) -> tuple[Segment, ...]:
        """The segments of ``axis``."""
        segs: tuple[Segment, ...] = getattr(self, axis)
        return segs

    def _check_timeline(self) -> None:
        seq = StepSequence(self)
        nyquist = self.reference_rate_hz / 2
        for axis in AXES:
            for i, seg in enumerate(self.segments(axis)):
                if seg.kind == "chirp":
                    top = max(seg.start_frequency_hz or 0.0, seg.end_frequency_hz or 0.0)
                    _require(
                        top < nyquist,
                        f"{axis}[{i}].end_frequency_hz",
                        f"expected below half the reference rate ({nyquist:g} Hz), got {top:g}",
                    )
        peak = seq.peak_abs_reference_rad()
        lim = self.limits
        for axis, limit_deg in (("roll", lim.max_abs_roll_deg), ("pitch", lim.max_abs_pitch_deg)):
            got = math.degrees(peak[axis])
            _require(
                got < limit_deg,
                axis,
                f"the reference reaches {got:.1f} deg, not below limits.max_abs_{axis}_deg "
                f"({limit_deg:g}): the run would abort on its own reference",
            )
        jump = math.degrees(seq.largest_jump_rad())
        _require(
            jump < lim.max_tracking_error_deg,
            "limits.max_tracking_error_deg",
            f"{lim.max_tracking_error_deg:g} deg is not above the card's largest reference "
            f"jump ({jump:.1f} deg): every such step would abort",
        )


def load_card(path: Path | str) -> StepCard:
    """Read and validate a card; a :class:`coaxgcs.errors.ConfigError` names file and key."""
    from coaxgcs.config import from_mapping, read_toml

    return from_mapping(StepCard, read_toml(path), path=path)
