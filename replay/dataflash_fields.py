"""The field names ArduPilot's DataFlash records have had, and how to read each variant.

A ``.bin`` carries its own formats (FMT records), but the names in them changed over the
years; a reader that knows one layout reads the others as empty columns. Seen in ArduPilot's
source and in real logs:

============  ==========================================  ===================================
record        ArduPilot 3.4 and later (2016-)             older
============  ==========================================  ===================================
time          ``TimeUS`` (µs since boot, first field)     ``TimeMS`` (ms since boot, 3.1-3.3);
                                                          none in Copter 3.1's ATT (dated by
                                                          pymavlink's clock, from GPS)
ATT target    ``DesRoll``/``DesPitch``/``DesYaw``         ``RollIn``/``PitchIn``/``YawIn``
                                                          (Copter 3.1)
RCOU          ``C1`` .. ``C14``                           ``Ch1`` .. ``Ch8`` (3.2-3.3),
                                                          ``Chan1`` .. ``Chan8`` (3.1)
RATE unit     degrees/s (3.5+; FMTU says so in 3.6+)      centidegrees/s (Copter up to 3.4),
                                                          told apart by the attitude itself
============  ==========================================  ===================================

Angles stay in the log's degrees here (pymavlink applies the centidegree scalings of the
``c``/``C`` format codes); the reader converts to radians.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from replay.flightlog import FloatArray

#: A record's time field and the seconds one count of it is, newest layout first.
TIME_FIELDS = (("TimeUS", 1e-6), ("TimeMS", 1e-3))
#: The key under which a record read by :func:`record` keeps pymavlink's own timestamp.
READER_TIME = "_timestamp"
#: ATT's attitude target, newest layout first.
ATT_TARGET_FIELDS = (("DesRoll", "DesPitch", "DesYaw"), ("RollIn", "PitchIn", "YawIn"))
#: RCOU's channel name prefixes, newest layout first ("C1", "Ch1", "Chan1").
RCOU_PREFIXES = ("C", "Ch", "Chan")


def record(m: Any) -> dict[str, Any]:
    """A DFReader message as a dict of its fields, plus pymavlink's timestamp (for layouts
    without a time field of their own)."""
    d: dict[str, Any] = m.to_dict()
    d[READER_TIME] = getattr(m, "_timestamp", np.nan)
    return d


def time_field(fields: dict[str, Any] | list[str]) -> tuple[str, float] | None:
    """The time field of a record layout (its field names) and its seconds per count."""
    for name, scale in TIME_FIELDS:
        if name in fields:
            return name, scale
    return None


def times_s(records: list[dict[str, Any]], own_clock: bool) -> FloatArray:
    """The records' times (s): from their own time field when ``own_clock`` (every record type
    used has one, all on the boot clock), else pymavlink's timestamps for every type alike."""
    tf = time_field(records[0]) if records else None
    if own_clock and tf is not None:
        name, scale = tf
        return np.array([r[name] for r in records], dtype=np.float64) * scale
    return np.array([r[READER_TIME] for r in records], dtype=np.float64)


def first_present(
    fields: dict[str, Any], variants: tuple[tuple[str, str, str], ...]
) -> tuple[str, str, str] | None:
    """The first of ``variants`` (three field names each) whose names a record has."""
    for names in variants:
        if all(n in fields for n in names):
            return names
    return None


def rcou_prefix(fields: dict[str, Any]) -> str | None:
    """The channel prefix of an RCOU record ("C", "Ch" or "Chan"), None if none matches."""
    for prefix in RCOU_PREFIXES:
        if f"{prefix}1" in fields:
            return prefix
    return None


#: RATE's unit, where the log's FMTU records do not say: ArduCopter up to 3.4 logged body rates
#: in centidegrees/s (gyro x AC_ATTITUDE_CONTROL_DEGX100), later versions in degrees/s. The
#: log's own attitude tells which: the rates are the derivative of the angles, and the two
#: units are a factor 100 apart, so a ratio of RMS values above this is centidegrees.
CENTIDEGREE_RATIO = 10.0


def rate_unit_scale(
    units: list[str] | None,
    rate_t: FloatArray,
    rate_deg: FloatArray,
    att_t: FloatArray,
    roll_deg: FloatArray,
) -> tuple[float, str | None]:
    """The factor that takes RATE's values to degrees/s, and a note when it is not 1.

    ``units`` are the RATE format's units from FMTU (pymavlink's ``DFFormat.units``, None
    without FMTU); ``rate_deg`` its roll rate ``R`` as logged, ``roll_deg`` ATT's roll."""
    if units:
        return 1.0, None  # FMTU came with ArduPilot 3.6+, which logs degrees/s
    ok = np.isfinite(roll_deg)
    if ok.sum() < 3 or rate_t.size < 3:
        return 1.0, None
    t, roll = att_t[ok], np.unwrap(roll_deg[ok], period=360.0)
    slope = np.gradient(roll, t)
    r = np.interp(t, rate_t, rate_deg)
    fin = np.isfinite(slope) & np.isfinite(r)
    moving = float(np.sqrt(np.mean(slope[fin] ** 2))) if fin.any() else 0.0
    if moving < 1.0:  # the attitude barely moves (< 1 deg/s RMS): nothing to judge by
        return 1.0, None
    ratio = float(np.sqrt(np.mean(r[fin] ** 2))) / moving
    if ratio > CENTIDEGREE_RATIO:
        return 0.01, (
            f"RATE is in centidegrees/s (an ArduCopter before 3.5; no FMTU units in the log: "
            f"its rates are {ratio:.0f}x the rate of change of ATT.Roll), divided by 100"
        )
    return 1.0, None
