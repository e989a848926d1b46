"""A coaxgcs MCAP log (topics of :mod:`replay.schema`) into a :class:`FlightLog`.

The vehicle topics come from :mod:`replay.schema`. What the flight-test session and the
off-board loop add is recognised by these conventions (same JSON style, units in names):

- the reference: topic :data:`REFERENCE_TOPIC` (or any topic ending in ``/reference``) with
  ``roll_rad``, ``pitch_rad``, ``yaw_rad``; else ``reference_roll_rad`` etc. in any topic (the
  off-board loop's ``/offboard/cycle``);
- the off-board controller's expectations, in any topic: ``expected_p_rad_s``,
  ``expected_q_rad_s``, ``expected_r_rad_s`` (the MPC's predicted next body rate) and
  ``expected_pwm_roll_us``, ``expected_pwm_pitch_us``, ``expected_pwm_yaw_us``;
- step markers: events (:data:`replay.schema.EVENTS`) of kind ``step_start`` / ``step_end``,
  with optional extra fields ``axis`` (roll, pitch, yaw) and ``to_rad`` (or ``target_rad``),
  the maneuver's target.

Every topic may carry ``vehicle_time_s``; a topic that does not (the ground station's own) is
put on the vehicle's clock by a straight-line fit of the attitude topic's vehicle time against
its receive time.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from replay import schema
from replay.errors import LogReadError
from replay.flightlog import (
    AXES,
    Clock,
    FlightLog,
    FloatArray,
    StepMarker,
    Stream,
    build,
    fit_clock,
    hold,
)
from replay.mcap_reader import FieldSelector, McapContent, Topic, read_mcap
from replay.mcap_streams import McapStreams, stream_of, vehicle_times

# The session's names, from the one definition its writer uses (replay.schema).
REFERENCE_TOPIC = schema.SESSION_REFERENCE.topic
REFERENCE_FIELDS = schema.CYCLE_REFERENCE_FIELDS
EXPECTED_RATE_FIELDS = schema.CYCLE_EXPECTED_RATE_FIELDS
EXPECTED_PWM_FIELDS = schema.CYCLE_EXPECTED_PWM_FIELDS
STEP_START_KINDS = (schema.STEP_START_KIND,)
STEP_END_KINDS = (schema.STEP_END_KIND,)
#: The session's event kind for a card abort (coaxgcs.session.machine's Mark).
ABORT_KIND = "abort"
#: Topics not decoded (raw frames are for re-decoding, not for plots).
SKIPPED_TOPICS = (schema.MAVLINK_RAW.topic,)
#: How long a held value stays valid on the attitude time base (longer means a link gap).
MAX_AGE_S = 0.5
#: The attitude and attitude-target angle fields, and the rate fields of the rates and the
#: attitude target (one list for the columns and for :func:`analysis_fields`).
ANGLE_FIELDS = tuple(f"{a}_rad" for a in AXES)
RATE_FIELDS = tuple(f"{r}_rad_s" for r in schema.BODY_RATES)


def _servo_fields(pwm_channels: tuple[int, int, int]) -> tuple[str, ...]:
    """The servo-output fields of the roll, pitch and yaw channels (1-based)."""
    return tuple(f"servo{c}_us" for c in pwm_channels)


def _clock(att: Topic, path: Path) -> Clock:
    """Receive time (Unix s) -> vehicle time (s since boot), from the attitude topic."""
    vt = att.columns.get("vehicle_time_s")
    if vt is None or not np.isfinite(vt).any():
        raise LogReadError(path, f"{att.name} has no vehicle_time_s field")
    return Clock(*fit_clock(att.log_time_s, vt))


def analysis_fields(pwm_channels: tuple[int, int, int] = (1, 2, 3)) -> FieldSelector:
    """The fields :func:`flightlog_from_content` uses, per topic (None: the whole topic).

    A topic whose schema holds nothing else is decoded in full; of any other (the off-board
    cycle's forty fields, the sixteen servo outputs) only these fields are parsed, and its
    stream is read in full only when it is looked up (:class:`replay.mcap_streams.McapStreams`).
    """
    common = {
        "vehicle_time_s",
        "run_time_s",
        *REFERENCE_FIELDS,
        *EXPECTED_RATE_FIELDS,
        *EXPECTED_PWM_FIELDS,
    }
    own = {
        schema.ATTITUDE.topic: ANGLE_FIELDS,
        schema.RATES.topic: RATE_FIELDS,
        schema.ATTITUDE_TARGET.topic: ANGLE_FIELDS + RATE_FIELDS,
        schema.SERVO_OUTPUT.topic: _servo_fields(pwm_channels),
        schema.LINK_HEALTH.topic: ("seq_lost_total",),
    }

    def select(topic: str, properties: dict[str, Any] | None) -> frozenset[str] | None:
        if topic == schema.EVENTS.topic:
            return None  # step markers and aborts: their texts too
        wanted = common.union(own.get(topic, ()))
        if topic == REFERENCE_TOPIC or topic.endswith("/reference"):
            wanted.update(schema.REFERENCE_ANGLE_FIELDS)
        if properties is not None and wanted.issuperset(properties):
            return None
        return frozenset(wanted)

    return select


def _last_boot(vt: FloatArray) -> tuple[slice, str | None]:
    """The samples after the vehicle's last clock restart (time jumping back by over 1 s)."""
    back = np.nonzero(np.diff(vt) < -1.0)[0]
    if back.size == 0:
        return slice(None), None
    k = int(back[-1]) + 1
    return slice(k, None), f"vehicle clock restarted {back.size} time(s); using the last boot"


def _reference_topic(topics: dict[str, Topic]) -> Topic | None:
    if REFERENCE_TOPIC in topics:
        return topics[REFERENCE_TOPIC]
    return next((t for name, t in topics.items() if name.endswith("/reference")), None)


def _find_fields(
    topics: dict[str, Topic], names: Sequence[str]
) -> tuple[Topic, list[FloatArray | None]] | None:
    for t in topics.values():
        if any(n in t.columns for n in names):
            return t, [t.columns.get(n) for n in names]
    return None


def _markers(ev: Topic | None, clock: Clock) -> list[StepMarker]:
    if ev is None or not ev.records:
        return []
    times = vehicle_times(ev, clock)
    targets = ev.columns.get(schema.STEP_TARGET_FIELD_OLD, ev.columns.get(schema.STEP_TARGET_FIELD))
    out: list[StepMarker] = []
    for k, rec in enumerate(ev.records):
        kind = rec.get("kind")
        if kind not in STEP_START_KINDS + STEP_END_KINDS:
            continue
        axis = rec.get(schema.STEP_AXIS_FIELD)
        axis = axis if axis in AXES else None
        target = float(targets[k]) if targets is not None and np.isfinite(targets[k]) else None
        out.append(
            StepMarker(
                t_s=float(times[k]),
                kind="start" if kind in STEP_START_KINDS else "end",
                axis=axis,
                target_rad=target,
                text=str(rec.get("text", "")),
            )
        )
    return out


def _aborts(ev: Topic | None, clock: Clock) -> list[tuple[float, str]]:
    """``(vehicle time, reason)`` of every card abort event."""
    if ev is None or not ev.records:
        return []
    times = vehicle_times(ev, clock)
    return [
        (float(times[k]), str(rec.get("text", "")))
        for k, rec in enumerate(ev.records)
        if rec.get("kind") == ABORT_KIND
    ]


def _card_origin(topics: dict[str, Topic]) -> float | None:
    """The vehicle time at which the log's card timeline starts (its time 0), or None.

    The session stamps its reference records with both ``vehicle_time_s`` and the card's
    ``run_time_s``; their difference is the card's origin on the vehicle clock (the median, so
    one late record does not move it).
    """
    ref = _reference_topic(topics)
    candidates = [ref] if ref is not None else []
    candidates += [t for t in topics.values() if t is not ref]
    for topic in candidates:
        vt, run = topic.columns.get("vehicle_time_s"), topic.columns.get("run_time_s")
        if vt is None or run is None:
            continue
        ok = np.isfinite(vt) & np.isfinite(run) & (run >= 0)
        if ok.any():
            return float(np.median(vt[ok] - run[ok]))
    return None


def flightlog_from_content(
    content: McapContent, path: Path | str, pwm_channels: tuple[int, int, int] = (1, 2, 3)
) -> FlightLog:
    """Map decoded topics onto the :class:`FlightLog` columns (see the module docstring).

    ``content`` is used up: the topics' time columns become the streams' (shifted in place)
    and the columns of a topic decoded in part are let go once used.
    """
    p = Path(path)
    topics = content.topics
    warnings = list(content.warnings)
    att = topics.get(schema.ATTITUDE.topic)
    if att is None or len(att) == 0:
        raise LogReadError(p, f"no {schema.ATTITUDE.topic} messages: nothing to analyse")
    clock = _clock(att, p)
    vt_all = att.columns["vehicle_time_s"]
    boot, note = _last_boot(vt_all)
    if note:
        warnings.append(f"{p}: {note}")
    vt = vt_all[boot].copy()  # the streams below shift the topics' own time columns in place

    def on_base(topic: Topic | None, fields: Sequence[FloatArray | None]) -> FloatArray | None:
        if topic is None or all(f is None for f in fields):
            return None
        t = vehicle_times(topic, clock)
        cols = np.column_stack([np.full(len(topic), np.nan) if f is None else f for f in fields])
        if same_base(t):
            return cols  # already sampled at the attitude's instants: hold would copy it as is
        return hold(t, cols, vt, MAX_AGE_S)

    increasing = vt.size < 2 or bool(np.all(np.diff(vt) > 0))

    def same_base(t: FloatArray) -> bool:
        return increasing and t.size == vt.size and bool(np.array_equal(t, vt))

    # The topics decoded in part (the off-board cycle, the servo outputs) first: their columns
    # are let go once used, before the attitude's own are stacked (the peak of the load).
    found_ref = _find_fields(topics, REFERENCE_FIELDS)
    found_rate = _find_fields(topics, EXPECTED_RATE_FIELDS)
    found_pwm = _find_fields(topics, EXPECTED_PWM_FIELDS)
    card_origin = _card_origin(topics)
    health = topics.get(schema.LINK_HEALTH.topic)
    if health is not None and "seq_lost_total" in health.columns:
        lost = health.columns["seq_lost_total"]
        if np.isfinite(lost).any() and np.nanmax(lost) > 0:
            warnings.append(f"{p}: the link lost {int(np.nanmax(lost))} frames (sequence numbers)")
    servo = topics.get(schema.SERVO_OUTPUT.topic)
    servo_cols = [servo.columns.get(f) for f in _servo_fields(pwm_channels)] if servo else []
    pwm = on_base(servo, servo_cols)
    if pwm is not None:
        pwm[pwm <= 0] = np.nan  # 0 µs means "output unused" in SERVO_OUTPUT_RAW
    predicted = on_base(*found_rate) if found_rate else None
    expected_pwm = on_base(*found_pwm) if found_pwm else None
    ref = _reference_topic(topics)
    ref_cols = on_base(
        ref, [ref.columns.get(f) for f in schema.REFERENCE_ANGLE_FIELDS] if ref else []
    )
    if ref_cols is None and found_ref is not None:
        ref_cols = on_base(*found_ref)
    target = topics.get(schema.ATTITUDE_TARGET.topic)
    target_cols = on_base(target, [target.columns.get(f) for f in ANGLE_FIELDS] if target else [])
    target_rates = on_base(target, [target.columns.get(f) for f in RATE_FIELDS] if target else [])
    rates = topics.get(schema.RATES.topic)
    rate_cols = on_base(rates, [rates.columns.get(f) for f in RATE_FIELDS] if rates else [])
    del found_ref, found_rate, found_pwm
    for topic in topics.values():
        if not topic.complete and topic is not att:
            topic.columns = {}  # no stream holds them (a stream of it reads the file again)
    angle = np.column_stack([att.columns.get(f, np.full(len(att), np.nan)) for f in ANGLE_FIELDS])

    if card_origin is not None:
        origin, time_axis = card_origin, "card time"
    else:
        origin, time_axis = (float(np.min(vt)) if vt.size else 0.0), "vehicle time"
    markers = [
        StepMarker(m.t_s - origin, m.kind, m.axis, m.target_rad, m.text)
        for m in _markers(topics.get(schema.EVENTS.topic), clock)
    ]
    aborts = tuple((t - origin, why) for t, why in _aborts(topics.get(schema.EVENTS.topic), clock))
    streams = _streams(p, topics, clock, origin)

    return build(
        path=p,
        source="mcap",
        vehicle_time_s=vt,
        angle_rad=angle[boot],
        rate_rad_s=rate_cols,
        reference_rad=ref_cols,
        target_rad=target_cols,
        target_rate_rad_s=target_rates,
        predicted_rate_rad_s=predicted,
        pwm_us=pwm,
        expected_pwm_us=expected_pwm,
        markers=tuple(markers),
        streams=streams,
        metadata=content.metadata,
        warnings=tuple(warnings),
        pwm_neutral_source="coaxgcs airframe",
        aborts=aborts,
        time_origin_s=origin,
        time_axis=time_axis,
    )


def _streams(
    path: Path, topics: dict[str, Topic], clock: Clock, origin: float
) -> McapStreams | dict[str, Stream]:
    """Every numeric stream (the topics' own time columns become the streams' times, shifted
    in place: call this last). Topics decoded in part are read in full when looked up."""
    names = [
        name
        for name, t in topics.items()
        if len(t) > 0 and (bool(t.columns) if t.complete else t.numeric)
    ]
    held = {n: stream_of(topics[n], clock, origin) for n in names if topics[n].complete}
    deferred = [n for n in names if not topics[n].complete]
    if not deferred:
        return held
    return McapStreams(path, names, held, deferred, clock, origin)


def load_mcap(
    path: Path | str,
    *,
    pwm_channels: tuple[int, int, int] = (1, 2, 3),
    progress: Callable[[float], None] | None = None,
) -> FlightLog:
    """Read a coaxgcs MCAP log into a :class:`FlightLog` (truncated files with a warning)."""
    content = read_mcap(
        path,
        skip_topics=SKIPPED_TOPICS,
        text_topics=[schema.EVENTS.topic],
        fields=analysis_fields(pwm_channels),
        progress=progress,
    )
    return flightlog_from_content(content, path, pwm_channels)
