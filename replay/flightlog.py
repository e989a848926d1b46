"""The one shape every log becomes: numpy columns on the vehicle's time base.

A :class:`FlightLog` holds

- ``t_s``: the vehicle's clock at each attitude sample, in seconds from the first one
  (``time_origin_s`` is that first sample's vehicle time, seconds since boot);
- per-axis columns ``(n, 3)`` in roll, pitch, yaw order, all on ``t_s``: angles, body rates,
  the logged reference, the vehicle's attitude target and target rates, the off-board
  controller's predicted ("expected") rates, the PWM of each axis's servo and its expected value.
  A column the log does not have is all NaN; a value older than its stream's staleness limit is
  NaN too, so a link gap shows as a hole rather than a held value;
- ``streams``: every numeric signal as logged, each on its own time base (for rerun and CSV);
- step markers, link gaps and the number of dropped samples, metadata and the reader's warnings.

Readers build it with :func:`build`; nothing here reads files.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

AXES: tuple[str, str, str] = ("roll", "pitch", "yaw")
Axis = Literal["roll", "pitch", "yaw"]


def axis_index(axis: str) -> int:
    """Column of ``axis`` in the ``(n, 3)`` arrays; raises ValueError naming the choices."""
    try:
        return AXES.index(axis)
    except ValueError:
        raise ValueError(f"unknown axis {axis!r}; expected one of {', '.join(AXES)}") from None


@dataclass(frozen=True)
class Stream:
    """One logged signal group on its own time base (``t_s`` on the log's time origin)."""

    name: str
    t_s: FloatArray
    columns: Mapping[str, FloatArray]


@dataclass(frozen=True)
class StepMarker:
    """A step start or end as the flight-test session marked it in the log."""

    t_s: float
    kind: Literal["start", "end"]
    axis: str | None = None
    target_rad: float | None = None
    text: str = ""


@dataclass(frozen=True)
class Gap:
    """A hole in the attitude stream longer than the log's gap threshold."""

    start_s: float
    end_s: float
    missing_samples: int

    @property
    def duration_s(self) -> float:
        """Length of the hole."""
        return self.end_s - self.start_s


@dataclass(frozen=True)
class FlightLog:
    """A flight log as numpy columns; see the module docstring for the conventions."""

    path: Path
    source: str  # "mcap", "tlog", "dataflash", "ulog", "synthetic"
    t_s: FloatArray
    angle_rad: FloatArray
    rate_rad_s: FloatArray
    reference_rad: FloatArray
    target_rad: FloatArray
    target_rate_rad_s: FloatArray
    predicted_rate_rad_s: FloatArray
    pwm_us: FloatArray
    expected_pwm_us: FloatArray
    time_origin_s: float = 0.0
    sample_period_s: float = float("nan")
    markers: tuple[StepMarker, ...] = ()
    gaps: tuple[Gap, ...] = ()
    dropped_samples: int = 0
    streams: Mapping[str, Stream] = field(default_factory=dict)
    metadata: Mapping[str, Mapping[str, str]] = field(default_factory=dict)
    warnings: tuple[str, ...] = ()
    pwm_neutral_us: tuple[float, float, float] = (1540.0, 1540.0, 1540.0)
    pwm_limits_us: tuple[float, float] = (1000.0, 2000.0)
    #: Where ``pwm_neutral_us`` comes from ("coaxgcs airframe", "SERVO1_TRIM" ...); None when
    #: the log does not say (the value is then only this SITL's default, not the vehicle's).
    pwm_neutral_source: str | None = None
    #: Card aborts the log records: (time on ``t_s``, reason).
    aborts: tuple[tuple[float, str], ...] = ()
    #: What ``t_s`` counts: "card time" (seconds of the card's timeline, as the console and
    #: ``card show`` give them) when the log holds a card, else "vehicle time" (from the first
    #: attitude sample). The table, the JSON and the figure all use this one axis.
    time_axis: str = "vehicle time"

    def __len__(self) -> int:
        return int(self.t_s.size)

    @property
    def duration_s(self) -> float:
        """Time from the first to the last attitude sample."""
        return float(self.t_s[-1] - self.t_s[0]) if self.t_s.size else 0.0

    @property
    def rate_hz(self) -> float:
        """Nominal attitude rate (1 / median sample period); NaN with fewer than two samples."""
        return 1.0 / self.sample_period_s if self.sample_period_s > 0 else float("nan")

    def has(self, column: FloatArray, axis: str) -> bool:
        """True when ``column`` holds at least one value for ``axis``."""
        return bool(np.isfinite(column[:, axis_index(axis)]).any())

    def step_reference(self, axis: str) -> tuple[FloatArray, str]:
        """The reference steps are found in: the logged reference, else the attitude target.

        Returns the column for ``axis`` and its name ("reference" or "attitude target").
        """
        i = axis_index(axis)
        if self.has(self.reference_rad, axis):
            return self.reference_rad[:, i], "reference"
        return self.target_rad[:, i], "attitude target"

    def expected_rate(self, axis: str) -> tuple[FloatArray, str]:
        """Figure 9's expected rate: the MPC's predicted rate (off-board runs), else the
        vehicle's target rate (on-board runs). Returns the column and where it came from."""
        i = axis_index(axis)
        if self.has(self.predicted_rate_rad_s, axis):
            return self.predicted_rate_rad_s[:, i], "MPC predicted rate"
        return self.target_rate_rad_s[:, i], "vehicle target rate"

    def in_gap(self, start_s: float, end_s: float) -> Gap | None:
        """The first link gap overlapping ``[start_s, end_s]``, if any."""
        for gap in self.gaps:
            if gap.start_s < end_s and gap.end_s > start_s:
                return gap
        return None


# --------------------------------------------------------------------------------------------
# Building


def hold(
    t_src: FloatArray, v_src: FloatArray, t_dst: FloatArray, max_age_s: float = np.inf
) -> FloatArray:
    """Zero-order hold of ``v_src`` (n,) or (n, k) sampled at ``t_src`` onto ``t_dst``.

    Each output is the latest source value at or before that instant; NaN before the first
    source sample and where the latest one is older than ``max_age_s``.
    """
    v_src = np.asarray(v_src, dtype=np.float64)
    shape = (t_dst.size, *v_src.shape[1:])
    if t_src.size == 0:
        return np.full(shape, np.nan)
    if t_src.size > 1 and not bool(np.all(np.diff(t_src) >= 0)):
        order = np.argsort(t_src, kind="stable")
        t_src, v_src = t_src[order], v_src[order]
    idx = np.searchsorted(t_src, t_dst, side="right") - 1
    latest = np.clip(idx, 0, None)
    out = v_src[latest].astype(np.float64, copy=True)
    stale = (idx < 0) | ((t_dst - t_src[latest]) > max_age_s)
    out[stale] = np.nan
    return out


@dataclass(frozen=True)
class Clock:
    """Receive time (Unix s) -> vehicle time (s since boot): ``(x - t0) * slope + intercept``,
    the line :func:`fit_clock` fits."""

    t0: float
    slope: float
    intercept: float

    def __call__(self, receive_s: FloatArray) -> FloatArray:
        """The vehicle times of ``receive_s``."""
        out: FloatArray = (receive_s - self.t0) * self.slope + self.intercept
        return out


def fit_clock(receive_s: FloatArray, vehicle_s: FloatArray) -> tuple[float, float, float]:
    """``(t0, slope, intercept)`` with ``vehicle = (receive - t0) * slope + intercept``.

    A straight line fitted to samples that carry both clocks (the receive delay's jitter
    averages out); a single sample gives a pure offset.
    """
    ok = np.isfinite(receive_s) & np.isfinite(vehicle_s)
    r, v = receive_s[ok], vehicle_s[ok]
    if r.size == 0:
        raise ValueError("no sample carries both clocks")
    t0 = float(r[0])
    if r.size < 2 or np.ptp(r) == 0:
        return t0, 1.0, float(v[0])
    slope, intercept = np.polyfit(r - t0, v, 1)
    return t0, float(slope), float(intercept)


def nan3(n: int) -> FloatArray:
    """An ``(n, 3)`` column of NaN: what a log without that signal gets (a read-only view of
    one value, so an absent signal costs no memory)."""
    return np.broadcast_to(np.float64(np.nan), (n, 3))


def spacings(t_s: FloatArray) -> FloatArray:
    """The positive spacings of the finite times in ``t_s``, in time order (a log's times
    may come unsorted or repeated)."""
    ts = t_s[np.isfinite(t_s)]
    dt = np.diff(ts)
    if (dt < 0).any():
        dt = np.diff(np.sort(ts))
    return dt[dt > 0]


def nominal_period(t_s: FloatArray) -> float:
    """A sample-time vector's nominal period: its median spacing (NaN with fewer than two
    distinct times)."""
    dt = spacings(t_s)
    return float(np.median(dt)) if dt.size else float("nan")


def count_dropped(dt: FloatArray, period: float, tolerance_periods: float) -> int:
    """Samples missing from spacings ``dt`` of nominal ``period``: ``round(dt / period) - 1``
    for each spacing of more than ``tolerance_periods`` periods."""
    late = dt[dt > tolerance_periods * period]
    return int(np.sum(np.rint(late / period) - 1))


def find_gaps(
    t_s: FloatArray, min_gap_s: float = 0.1, gap_periods: float = 5.0
) -> tuple[float, tuple[Gap, ...], int]:
    """Nominal period, holes and dropped samples of a sorted sample-time vector.

    A spacing of more than 1.5 periods counts ``round(dt / period) - 1`` dropped samples; one
    longer than both ``min_gap_s`` and ``gap_periods`` periods is also a :class:`Gap`.
    """
    period = nominal_period(t_s)
    if not period > 0:
        return float("nan"), (), 0
    dt = np.diff(t_s)
    dropped = count_dropped(dt, period, 1.5)
    threshold = max(min_gap_s, gap_periods * period)
    gaps = tuple(
        Gap(float(t_s[i]), float(t_s[i + 1]), int(np.rint(dt[i] / period)) - 1)
        for i in np.flatnonzero(dt > threshold)
    )
    return period, gaps, dropped


def build(
    *,
    path: Path | str,
    source: str,
    vehicle_time_s: FloatArray,
    angle_rad: FloatArray,
    rate_rad_s: FloatArray | None = None,
    reference_rad: FloatArray | None = None,
    target_rad: FloatArray | None = None,
    target_rate_rad_s: FloatArray | None = None,
    predicted_rate_rad_s: FloatArray | None = None,
    pwm_us: FloatArray | None = None,
    expected_pwm_us: FloatArray | None = None,
    markers: tuple[StepMarker, ...] = (),
    streams: Mapping[str, Stream] | None = None,
    metadata: Mapping[str, Mapping[str, str]] | None = None,
    warnings: tuple[str, ...] = (),
    dropped_samples: int | None = None,
    pwm_neutral_us: tuple[float, float, float] = (1540.0, 1540.0, 1540.0),
    pwm_limits_us: tuple[float, float] = (1000.0, 2000.0),
    pwm_neutral_source: str | None = None,
    aborts: tuple[tuple[float, str], ...] = (),
    time_origin_s: float | None = None,
    time_axis: str = "vehicle time",
) -> FlightLog:
    """A :class:`FlightLog` from columns already on the attitude samples' vehicle times.

    ``vehicle_time_s`` is the vehicle's clock (any origin); the log's ``t_s`` is
    ``vehicle_time - time_origin_s``, by default from the first sample (``t_s`` starts at zero),
    and ``time_axis`` names it. Samples are sorted by time and exact duplicates dropped.
    ``streams``, ``markers`` and ``aborts`` must already be on the same origin as ``t_s``.
    ``dropped_samples`` overrides the count inferred from the spacing (a reader that knows
    better, e.g. from sequence numbers).
    """
    vt = np.asarray(vehicle_time_s, dtype=np.float64)
    n0 = vt.size
    keep: slice | NDArray[np.intp]
    if n0 < 2 or bool(np.all(np.diff(vt) > 0)):
        keep = slice(None)  # already in order: no copies
    else:
        order = np.argsort(vt, kind="stable")
        keep = order[np.concatenate(([True], np.diff(vt[order]) > 0))]
    t = vt[keep]
    first = float(t[0]) if t.size else 0.0
    origin = first if time_origin_s is None else float(time_origin_s)
    t = t - origin
    n = t.size

    def col(a: FloatArray | None) -> FloatArray:
        if a is None:
            return nan3(n)
        arr = np.asarray(a, dtype=np.float64)
        if arr.shape != (n0, 3):
            raise ValueError(f"expected a column of shape ({n0}, 3), got {arr.shape}")
        return arr[keep]

    period, gaps, inferred = find_gaps(t)
    return FlightLog(
        path=Path(path),
        source=source,
        t_s=t,
        angle_rad=col(angle_rad),
        rate_rad_s=col(rate_rad_s),
        reference_rad=col(reference_rad),
        target_rad=col(target_rad),
        target_rate_rad_s=col(target_rate_rad_s),
        predicted_rate_rad_s=col(predicted_rate_rad_s),
        pwm_us=col(pwm_us),
        expected_pwm_us=col(expected_pwm_us),
        time_origin_s=origin,
        sample_period_s=period,
        markers=tuple(sorted(markers, key=lambda m: m.t_s)),
        gaps=gaps,
        dropped_samples=inferred if dropped_samples is None else dropped_samples,
        # A reader's own mapping (one that decodes when looked up) is kept as it is.
        streams=dict(streams) if isinstance(streams, dict) else (streams or {}),
        metadata=dict(metadata or {}),
        warnings=warnings,
        pwm_neutral_us=pwm_neutral_us,
        pwm_limits_us=pwm_limits_us,
        time_axis=time_axis,
        pwm_neutral_source=pwm_neutral_source,
        aborts=aborts,
    )
