"""Other autopilots' logs into the same :class:`FlightLog`: ArduPilot/PX4 telemetry logs
(``.tlog``) and ArduPilot DataFlash logs (``.bin``) through pymavlink's reader classes, PX4
logs (``.ulg``) through pyulog.

Files are opened by explicit reader class (:class:`pymavlink.mavutil.mavlogfile`,
:class:`pymavlink.DFReader.DFReader_binary`), never through ``mavutil.mavlink_connection``,
which runs a path containing ``/bin/`` as a program. pymavlink comes from :mod:`replay.mavlink`,
the set-up the ground station's codec shares, so that whichever module imports it first, the
process gets MAVLink 2 and ArduPilot's dialect (``ardupilotmega``, a superset of common).

The readers' own chatter (pymavlink's "bad header" lines, pyulog's warnings, both printed
on stdout or stderr) is captured and summarised in one warning per log, so that stdout holds
only what the command prints (a ``--json`` document) and a damaged file gives one line, not
thousands.

What each format gives (columns it lacks stay NaN):

========  ==========================  ===============================  =====================
format    angles and rates            attitude target / reference      PWM
========  ==========================  ===============================  =====================
.tlog     ATTITUDE                    ATTITUDE_TARGET; the ground's    SERVO_OUTPUT_RAW
                                      SET_ATTITUDE_TARGET as reference
.bin      ATT (deg), RATE (deg/s)     ATT.Des* (or .*In), RATE.*Des    RCOU (C, Ch or Chan)
.ulg      vehicle_attitude (q),       vehicle_attitude_setpoint,       actuator_outputs
          vehicle_angular_velocity    vehicle_rates_setpoint
========  ==========================  ===============================  =====================

The servo outputs of the three axes are ``pwm_channels`` (1-based), (1, 2, 3) unless told.
"""

from __future__ import annotations

import contextlib
import io
import math
import os
import re
import sys
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import IO, Any

import numpy as np

from controller.quaternion import euler_from_quaternion
from replay.errors import LogReadError
from replay.flightlog import (
    Clock,
    FlightLog,
    FloatArray,
    Stream,
    build,
    count_dropped,
    fit_clock,
    hold,
    nominal_period,
    spacings,
)

Progress = Callable[[float], None]
MAX_AGE_S = 0.5


@contextlib.contextmanager
def quiet_reader(
    path: Path, warnings: list[str], fds: bool = False
) -> Iterator[Callable[[Progress | None], Progress | None]]:
    """Capture what a reader prints (stdout and stderr) and add one summary warning.

    ``fds`` also captures file descriptors 1 and 2, for readers whose C parts print there
    (pymavlink's DataFlash indexer writes its "bad header" lines to the C ``stderr``).

    Yields ``unmuted``: it wraps the caller's progress callback so that each call runs with
    the process's own streams and descriptors, its output the caller's (a progress bar on
    stderr), not the reader's chatter.
    """
    capture = _Capture(fds)
    capture.start()
    try:
        yield capture.unmuted
    finally:
        capture.stop()
        summary = summarize_chatter(capture.text())
        if summary:
            warnings.append(f"{path}: {summary}")


class _Capture:
    """sys.stdout and sys.stderr (and with ``fds`` the descriptors 1 and 2) pointed at a sink,
    with a way to step outside for a moment."""

    def __init__(self, fds: bool) -> None:
        self.fds = fds
        self.sink = io.StringIO()
        self.own = (sys.stdout, sys.stderr)
        self.saved: list[int] = []
        self.tmp: IO[bytes] | None = None

    def start(self) -> None:
        if self.fds:
            import tempfile

            _flush(self.own)
            self.tmp = tempfile.TemporaryFile()  # noqa: SIM115 (closed by stop())
            self.saved = [os.dup(1), os.dup(2)]
            self._fds_to(self.tmp.fileno(), self.tmp.fileno())
        sys.stdout = sys.stderr = self.sink

    def stop(self) -> None:
        sys.stdout, sys.stderr = self.own
        if self.tmp is not None:
            self._fds_to(*self.saved)
            for fd in self.saved:
                os.close(fd)
            self.tmp.seek(0)
            self.sink.write(self.tmp.read().decode("utf-8", errors="replace"))
            self.tmp.close()
            self.tmp = None

    def text(self) -> str:
        """What the reader printed."""
        return self.sink.getvalue()

    def _fds_to(self, out_fd: int, err_fd: int) -> None:
        _libc_fflush()  # C stdio's buffered output goes where it was written, before the move
        os.dup2(out_fd, 1)
        os.dup2(err_fd, 2)

    def unmuted(self, fn: Progress | None) -> Progress | None:
        """``fn`` run outside the capture (None stays None)."""
        if fn is None:
            return None

        def call(share: float) -> None:
            sys.stdout, sys.stderr = self.own
            if self.tmp is not None:
                self._fds_to(*self.saved)
            try:
                fn(share)
            finally:
                _flush(self.own)
                if self.tmp is not None:
                    self._fds_to(self.tmp.fileno(), self.tmp.fileno())
                sys.stdout = sys.stderr = self.sink

        return call


def _flush(streams: Iterable[Any]) -> None:
    for stream in streams:
        with contextlib.suppress(Exception):
            stream.flush()


def _libc_fflush() -> None:
    """Flush every C stdio stream (its buffered stdout would otherwise land late)."""
    import ctypes  # only where a capture of descriptors needs it

    fflush: Any = getattr(ctypes.CDLL(None), "fflush", None)
    if fflush is not None:
        fflush(None)


def summarize_chatter(text: str) -> str | None:
    """One line for a reader's printed complaints: how many, of which kinds, the first one."""
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    if not lines:
        return None
    kinds: dict[str, int] = {}
    for ln in lines:
        # The kind is the text before the first number ("bad header 0x12 0x34 at 56").
        kind = re.split(r"\s(?:0x[0-9a-fA-F]+|\d+)\b", ln, maxsplit=1)[0].rstrip(" :,")[:60]
        kinds[kind] = kinds.get(kind, 0) + 1
    top = sorted(kinds.items(), key=lambda kv: -kv[1])[:3]
    what = ", ".join(f"{n} x {k!r}" for k, n in top)
    more = f" and {len(kinds) - 3} other kinds" if len(kinds) > 3 else ""
    return f"the reader reported {len(lines)} problems ({what}{more}); first: {lines[0][:120]}"


def _rows(records: list[dict[str, float]], fields: Iterable[str]) -> dict[str, FloatArray]:
    return {f: np.array([r.get(f, math.nan) for r in records], dtype=np.float64) for f in fields}


def _assemble(
    path: Path,
    source: str,
    t: FloatArray,
    angle: FloatArray,
    series: dict[str, tuple[FloatArray, FloatArray] | None],
    streams: dict[str, Stream],
    warnings: list[str],
    jitter_periods: float | None = None,
    neutral: tuple[tuple[float, float, float], str] | None = None,
    looked_for: dict[str, str] | None = None,
) -> FlightLog:
    """Hold every ``series`` (its times, (n, 3) values) onto the attitude times ``t``.

    ``jitter_periods``: spacings up to this many nominal periods are the logger's normal
    jitter, not drops (see :func:`dropped_beyond_jitter`); None counts every late sample.
    ``neutral`` is the servo neutral the log's parameters give, with its source.
    ``looked_for`` names, per Figure 9 panel's signal, what the format was searched for: a
    signal without data gets one warning line saying so."""
    columns: dict[str, FloatArray | None] = {}
    for name, s in series.items():
        columns[name] = (
            None
            if s is None or s[0].size == 0
            else hold(s[0], s[1], t, max_age(s[0], jitter_periods or LOGGER_JITTER_PERIODS))
        )
    for name, (panel, what) in _PANELS.items():
        col = columns.get(name)
        if col is None or not np.isfinite(col).any():
            where = (looked_for or {}).get(name, "")
            warnings.append(
                f"{path}: no {what} in this log (panel {panel} will be empty)"
                + (f"; looked for {where}" if where else "")
            )
    origin = float(t.min()) if t.size else 0.0
    shifted = {
        k: Stream(v.name, v.t_s - origin, v.columns) for k, v in streams.items() if v.t_s.size
    }
    return build(
        path=path,
        source=source,
        vehicle_time_s=t,
        angle_rad=angle,
        streams=shifted,
        warnings=tuple(warnings),
        rate_rad_s=columns.get("rate_rad_s"),
        reference_rad=columns.get("reference_rad"),
        target_rad=columns.get("target_rad"),
        target_rate_rad_s=columns.get("target_rate_rad_s"),
        pwm_us=columns.get("pwm_us"),
        dropped_samples=None
        if jitter_periods is None
        else dropped_beyond_jitter(t, jitter_periods),
        pwm_neutral_us=neutral[0] if neutral else (1540.0, 1540.0, 1540.0),
        pwm_neutral_source=neutral[1] if neutral else None,
    )


#: An autopilot's logger (PX4's, ArduPilot's) takes a topic's samples as they are published,
#: so one spacing of twice the nominal interval now and then is normal; a drop is a spacing
#: beyond this many nominal intervals.
LOGGER_JITTER_PERIODS = 2.5


def max_age(t_src: FloatArray, jitter_periods: float = LOGGER_JITTER_PERIODS) -> float:
    """How long a sample of a series stays valid when held onto the attitude times:
    ``MAX_AGE_S``, or for a series logged more slowly (telemetry at 2-4 Hz) until its next
    sample is due, allowing the logger's jitter (``jitter_periods`` of its nominal interval),
    so that a 3 Hz series is not blank between its samples."""
    period = nominal_period(t_src)
    return max(MAX_AGE_S, jitter_periods * period) if period > 0 else MAX_AGE_S


#: Figure 9's signals per panel: (panel, what it shows).
_PANELS = {"rate_rad_s": ("(b)", "body rates"), "pwm_us": ("(c)", "servo outputs")}


def servo_trims(
    params: dict[str, float], channels: tuple[int, int, int]
) -> tuple[tuple[float, float, float], str] | None:
    """The ``SERVOn_TRIM`` of the three channels from ArduPilot parameters, if all are set."""
    names = [f"SERVO{c}_TRIM" for c in channels]
    if not all(n in params and math.isfinite(params[n]) for n in names):
        return None
    trims = tuple(float(params[n]) for n in names)
    return (trims[0], trims[1], trims[2]), "/".join(names)


#: ArduPilot's SERVOn_FUNCTION values of the control surfaces, by axis (a plane's).
_SURFACE_FUNCTIONS = {"roll": 4, "pitch": 19, "yaw": 21}  # aileron, elevator, rudder


def surface_channels(
    params: dict[str, float], default: tuple[int, int, int]
) -> tuple[tuple[int, int, int], str | None]:
    """The servo outputs driving roll, pitch and yaw according to ``SERVOn_FUNCTION`` (the
    first channel of each surface's function), else ``default``; and a note when used."""
    found: list[int] = []
    for fn in _SURFACE_FUNCTIONS.values():
        chans = sorted(
            int(name[5:-9])
            for name, v in params.items()
            if name.startswith("SERVO") and name.endswith("_FUNCTION") and name[5:-9].isdigit()
            and v == fn
        )  # fmt: skip
        if not chans:
            return default, None
        found.append(chans[0])
    chosen = (found[0], found[1], found[2])
    return chosen, f"servo outputs {chosen} from SERVOn_FUNCTION (aileron, elevator, rudder)"


def dropped_beyond_jitter(t: FloatArray, jitter_periods: float = LOGGER_JITTER_PERIODS) -> int:
    """Samples missing from ``t``, judged against its own nominal interval (the median
    spacing), where spacings up to ``jitter_periods`` intervals are not drops."""
    dt = spacings(t)
    return count_dropped(dt, float(np.median(dt)), jitter_periods) if dt.size else 0


# --------------------------------------------------------------------------------------------
# MAVLink telemetry logs


#: The message types a ``.tlog`` is read for.
TLOG_TYPES = [
    "ATTITUDE",
    "ATTITUDE_TARGET",
    "SERVO_OUTPUT_RAW",
    "SET_ATTITUDE_TARGET",
    "PARAM_VALUE",
]


def load_tlog(
    path: Path | str,
    *,
    pwm_channels: tuple[int, int, int] = (1, 2, 3),
    progress: Progress | None = None,
) -> FlightLog:
    """A MAVLink telemetry log (8-byte timestamp + frame records) into a :class:`FlightLog`.

    Read with pymavlink's indexed reader (:class:`~pymavlink.mavutil.mavmmaplog`, what
    ``mavlogdump.py`` uses: frames of other types are skipped by their length, not decoded),
    robust to bad frames. A log spanning reboots of the vehicle is put on one time axis
    (:mod:`replay.boot_sessions`)."""
    from replay.boot_sessions import boot_sessions

    p = Path(path)
    size = max(1, p.stat().st_size)
    got: dict[str, list[dict[str, Any]]] = {k: [] for k in TLOG_TYPES}
    warnings: list[str] = []
    with quiet_reader(p, warnings) as unmuted:
        shown = unmuted(progress)
        mlog = _open_tlog(p, shown)
        try:
            n = 0
            while True:
                m = mlog.recv_match(type=TLOG_TYPES)
                if m is None:
                    break
                d = m.to_dict()
                d["_receive_s"] = getattr(m, "_timestamp", math.nan)
                got[m.get_type()].append(d)
                n += 1
                if shown is not None and n % 5000 == 0:
                    shown(0.5 + 0.5 * mlog.f.tell() / size)
            if shown is not None:
                shown(1.0)
        finally:
            mlog.close()
    att = got["ATTITUDE"]
    if not att:
        raise LogReadError(p, "no ATTITUDE messages: nothing to analyse")
    a = _rows(att, ["time_boot_ms", "roll", "pitch", "yaw", "rollspeed", "pitchspeed", "yawspeed"])
    receive = np.array([r["_receive_s"] for r in att])
    boot_s = a["time_boot_ms"] / 1000.0
    sessions = boot_sessions(boot_s, receive)
    for before, after, at in sessions.reboots:
        warnings.append(
            f"{p}: the vehicle rebooted {at:.1f} s into the log (time_boot_ms went back from "
            f"{before:.1f} s to {after:.1f} s): its boot sessions are joined on the ground's "
            "receive clock"
        )

    def vehicle_s(recs: list[dict[str, Any]], field: str, scale: float) -> FloatArray:
        v = np.array([r[field] for r in recs], dtype=np.float64) * scale
        return sessions.join(v, np.array([r["_receive_s"] for r in recs]))

    t = sessions.join(boot_s, receive)
    clock = Clock(*fit_clock(receive, t))
    angle = np.column_stack([a["roll"], a["pitch"], a["yaw"]])
    rates = np.column_stack([a["rollspeed"], a["pitchspeed"], a["yawspeed"]])
    series: dict[str, tuple[FloatArray, FloatArray] | None] = {"rate_rad_s": (t, rates)}
    streams = {
        "ATTITUDE": Stream("ATTITUDE", t, {k: v for k, v in a.items() if k != "time_boot_ms"})
    }

    def quats(recs: list[dict[str, Any]]) -> FloatArray:
        q = np.array([r["q"] for r in recs], dtype=np.float64).reshape(-1, 4)
        return euler_from_quaternion(q)

    tgt = got["ATTITUDE_TARGET"]
    if tgt:
        tt = _rows(tgt, ["body_roll_rate", "body_pitch_rate", "body_yaw_rate"])
        ttime = vehicle_s(tgt, "time_boot_ms", 1e-3)
        target = quats(tgt)
        series["target_rad"] = (ttime, target)
        trates = np.column_stack([tt["body_roll_rate"], tt["body_pitch_rate"], tt["body_yaw_rate"]])
        series["target_rate_rad_s"] = (ttime, trates)
        streams["ATTITUDE_TARGET"] = Stream(
            "ATTITUDE_TARGET", ttime, {"roll": target[:, 0], "body_roll_rate": trates[:, 0]}
        )
    sent = got["SET_ATTITUDE_TARGET"]
    if sent:
        # The ground's own clock stamps these: put them on the vehicle's through the fit.
        rs = np.array([r["_receive_s"] for r in sent])
        series["reference_rad"] = (clock(rs), quats(sent))
    params = {
        str(r.get("param_id", "")): float(r.get("param_value", math.nan))
        for r in got["PARAM_VALUE"]
    }
    if pwm_channels == (1, 2, 3):  # not chosen by the user: the parameters may know better
        pwm_channels, note = surface_channels(params, pwm_channels)
        if note:
            warnings.append(f"{p}: {note}")
    servo = got["SERVO_OUTPUT_RAW"]
    if servo:
        fields = [f"servo{c}_raw" for c in range(1, 17)]
        s = _rows(servo, fields)
        st = vehicle_s(servo, "time_usec", 1e-6)
        pwm = np.column_stack([s[f"servo{c}_raw"] for c in pwm_channels])
        pwm[pwm <= 0] = np.nan
        series["pwm_us"] = (st, pwm)
        streams["SERVO_OUTPUT_RAW"] = Stream("SERVO_OUTPUT_RAW", st, s)
    return _assemble(
        p,
        "tlog",
        t,
        angle,
        series,
        streams,
        warnings,
        neutral=servo_trims(params, pwm_channels),
        looked_for={"pwm_us": f"SERVO_OUTPUT_RAW.servo{pwm_channels[0]}_raw"},
    )


def _open_tlog(p: Path, progress: Progress | None) -> Any:
    """pymavlink's indexed reader on ``p``, parsing robustly (a bad frame is BAD_DATA, not an
    exception); its indexing pass reports the first half of ``progress``."""
    from replay.mavlink import mavutil

    def indexed(pct: int) -> None:
        if progress is not None:
            progress(pct / 200.0)

    try:
        mlog = mavutil.mavmmaplog(str(p), progress_callback=indexed)
    except OSError as exc:
        raise LogReadError(p, f"cannot open: {exc.strerror}") from None
    except Exception as exc:  # the indexer trips over a malformed first frame of a type
        raise LogReadError(p, f"not a MAVLink telemetry log: {exc}") from None
    mlog.robust_parsing = True
    mlog.mav.robust_parsing = True
    return mlog


# --------------------------------------------------------------------------------------------
# ArduPilot DataFlash logs


def load_dataflash(
    path: Path | str,
    *,
    pwm_channels: tuple[int, int, int] = (1, 2, 3),
    progress: Progress | None = None,
) -> FlightLog:
    """An ArduPilot DataFlash log (``.bin``) into a :class:`FlightLog` (degrees -> radians).

    Every layout ArduPilot has written is read (:mod:`replay.dataflash_fields`): ``TimeUS`` or
    ``TimeMS`` times, ``DesRoll`` or ``RollIn`` targets, ``C1`` / ``Ch1`` / ``Chan1`` servos."""
    from replay import dataflash_fields as dff
    from replay.mavlink import DFReader

    p = Path(path)
    warnings: list[str] = []
    got: dict[str, list[dict[str, Any]]] = {
        "ATT": [], "ANG": [], "RATE": [], "RCOU": [], "PARM": []
    }  # fmt: skip
    with quiet_reader(p, warnings, fds=True) as unmuted:
        shown = unmuted(progress)
        try:
            dlog = DFReader.DFReader_binary(str(p), zero_time_base=False)
        except OSError as exc:
            raise LogReadError(p, f"cannot open: {exc.strerror}") from None
        except Exception as exc:  # DFReader raises bare exceptions on malformed headers
            raise LogReadError(p, f"not a DataFlash log: {exc}") from None
        n = 0
        while True:
            m = dlog.recv_match(type=list(got))
            if m is None:
                break
            got[m.get_type()].append(dff.record(m))
            n += 1
            if shown is not None and n % 5000 == 0:
                shown(dlog.offset / max(1, dlog.data_len))
        if shown is not None:
            shown(1.0)
    rate_id = dlog.name_to_id.get("RATE")
    rate_units = getattr(dlog.formats[rate_id], "units", None) if rate_id is not None else None
    # ArduCopter 4.6+ logs its attitude controller at the loop rate as ANG (same fields,
    # degrees) when LOG_BITMASK asks for fast attitude; ATT then stays at 10 Hz.
    att = "ANG" if len(got["ANG"]) > len(got["ATT"]) else "ATT"
    if not got[att]:
        raise LogReadError(p, "no ATT messages: nothing to analyse")
    # Times from the records' own boot clock (TimeUS or TimeMS) when every type used has one;
    # a layout without (Copter 3.1's ATT) puts every type on pymavlink's clock instead.
    used = [k for k in (att, "RATE", "RCOU") if got[k]]
    own_clock = all(dff.time_field(got[k][0]) is not None for k in used)
    if not own_clock:
        # pymavlink dates such a record by the timed record before it; one before any has 0.
        undated = 0
        for k in used:
            kept = [r for r in got[k] if r[dff.READER_TIME] > 0]
            undated += len(got[k]) - len(kept)
            got[k] = kept
        warnings.append(
            f"{p}: {att} has no TimeUS or TimeMS field: times from pymavlink's clock (each "
            f"record dated by the timed record before it; {undated} before any left out)"
        )
        if not got[att]:
            raise LogReadError(p, f"no {att} message dated by the log: nothing to analyse")
    drop = {dff.READER_TIME, "TimeUS", "TimeMS", "mavpackettype"}
    rad = math.pi / 180.0
    first = got[att][0]
    des = dff.first_present(first, dff.ATT_TARGET_FIELDS) or dff.ATT_TARGET_FIELDS[0]
    a = _rows(got[att], [k for k in first if k not in drop])
    t = dff.times_s(got[att], own_clock)
    nan = np.full(t.size, math.nan)
    angle = np.column_stack([a.get(k, nan) for k in ("Roll", "Pitch", "Yaw")]) * rad
    target = np.column_stack([a.get(k, nan) for k in des]) * rad
    series: dict[str, tuple[FloatArray, FloatArray] | None] = {"target_rad": (t, target)}
    streams = {att: Stream(att, t, a)}
    if got["RATE"]:
        r = _rows(got["RATE"], [k for k in got["RATE"][0] if k not in drop])
        rt = dff.times_s(got["RATE"], own_clock)
        rnan = np.full(rt.size, math.nan)
        scale, note = dff.rate_unit_scale(rate_units, rt, r.get("R", rnan), t, a.get("Roll", nan))
        if note:
            warnings.append(f"{p}: {note}")

        def rate(*names: str) -> FloatArray:
            return np.column_stack([r.get(k, rnan) for k in names]) * (rad * scale)

        series["rate_rad_s"] = (rt, rate("R", "P", "Y"))
        series["target_rate_rad_s"] = (rt, rate("RDes", "PDes", "YDes"))
        streams["RATE"] = Stream("RATE", rt, r)
    params = {
        str(m.get("Name", "")): float(m.get("Value", math.nan)) for m in got["PARM"] if "Name" in m
    }
    if pwm_channels == (1, 2, 3):  # not chosen by the user: the parameters may know better
        pwm_channels, note = surface_channels(params, pwm_channels)
        if note:
            warnings.append(f"{p}: {note}")
    prefix = dff.rcou_prefix(got["RCOU"][0]) if got["RCOU"] else None
    if prefix is not None:
        c = _rows(got["RCOU"], [k for k in got["RCOU"][0] if k not in drop])
        ct = dff.times_s(got["RCOU"], own_clock)
        cnan = np.full(ct.size, math.nan)
        pwm = np.column_stack([c.get(f"{prefix}{k}", cnan) for k in pwm_channels])
        pwm[pwm <= 0] = np.nan
        series["pwm_us"] = (ct, pwm)
        streams["RCOU"] = Stream("RCOU", ct, c)
    rcou_names = "/".join(f"{pre}{pwm_channels[0]}" for pre in dff.RCOU_PREFIXES)
    return _assemble(
        p,
        "dataflash",
        t,
        angle,
        series,
        streams,
        warnings,
        LOGGER_JITTER_PERIODS,
        neutral=servo_trims(params, pwm_channels),
        looked_for={"rate_rad_s": "RATE.R/P/Y", "pwm_us": f"RCOU.{rcou_names}"},
    )


# --------------------------------------------------------------------------------------------
# PX4 ULog


_ULOG_TOPICS = [
    "vehicle_attitude",
    "vehicle_angular_velocity",
    "vehicle_attitude_setpoint",
    "vehicle_rates_setpoint",
    "actuator_outputs",
]


def load_ulog(
    path: Path | str,
    *,
    pwm_channels: tuple[int, int, int] = (1, 2, 3),
    progress: Progress | None = None,
) -> FlightLog:
    """A PX4 ULog (``.ulg``) into a :class:`FlightLog` (µs timestamps, quaternions)."""
    from pyulog import ULog

    p = Path(path)
    warnings: list[str] = []
    with quiet_reader(p, warnings):
        try:
            ulog = ULog(str(p), message_name_filter_list=_ULOG_TOPICS)
        except OSError as exc:
            raise LogReadError(p, f"cannot open: {exc.strerror}") from None
        except Exception as exc:  # pyulog raises ULogException and struct errors
            raise LogReadError(p, f"not a ULog file: {exc}") from None
    if progress is not None:
        progress(1.0)
    data = {d.name: d.data for d in ulog.data_list if d.multi_id == 0}
    att = data.get("vehicle_attitude")
    if att is None or att["timestamp"].size == 0:
        raise LogReadError(p, "no vehicle_attitude messages: nothing to analyse")
    t = att["timestamp"] / 1e6
    angle = euler_from_quaternion(np.column_stack([att[f"q[{k}]"] for k in range(4)]))
    series: dict[str, tuple[FloatArray, FloatArray] | None] = {}
    streams = {
        "vehicle_attitude": Stream(
            "vehicle_attitude", t, {"roll": angle[:, 0], "pitch": angle[:, 1], "yaw": angle[:, 2]}
        )
    }
    for name, d in data.items():
        if name == "vehicle_attitude":
            continue
        ts = d["timestamp"] / 1e6
        cols = {k: v.astype(np.float64) for k, v in d.items() if k != "timestamp"}
        streams[name] = Stream(name, ts, cols)
        if name == "vehicle_angular_velocity":
            series["rate_rad_s"] = (ts, np.column_stack([cols[f"xyz[{k}]"] for k in range(3)]))
        elif name == "vehicle_attitude_setpoint":
            if "q_d[0]" in cols:
                q = np.column_stack([cols[f"q_d[{k}]"] for k in range(4)])
                series["target_rad"] = (ts, euler_from_quaternion(q))
            elif "roll_body" in cols:
                series["target_rad"] = (
                    ts,
                    np.column_stack([cols["roll_body"], cols["pitch_body"], cols["yaw_body"]]),
                )
        elif name == "vehicle_rates_setpoint":
            series["target_rate_rad_s"] = (
                ts,
                np.column_stack([cols["roll"], cols["pitch"], cols["yaw"]]),
            )
        elif name == "actuator_outputs":
            pwm = np.column_stack([cols[f"output[{c - 1}]"] for c in pwm_channels])
            pwm[pwm <= 0] = np.nan
            series["pwm_us"] = (ts, pwm)
    if "rate_rad_s" not in series and "rollspeed" in att:
        # Older PX4 logs carry the body rates in vehicle_attitude itself.
        series["rate_rad_s"] = (
            t,
            np.column_stack([att[f].astype(np.float64) for f in _OLD_PX4_RATES]),
        )
    if ulog.dropouts:
        warnings.append(f"{p}: the log reports {len(ulog.dropouts)} dropouts")
    return _assemble(
        p,
        "ulog",
        t,
        angle,
        series,
        streams,
        warnings,
        LOGGER_JITTER_PERIODS,
        looked_for={
            "rate_rad_s": "vehicle_angular_velocity.xyz, vehicle_attitude.rollspeed",
            "pwm_us": f"actuator_outputs.output[{pwm_channels[0] - 1}]",
        },
    )


_OLD_PX4_RATES = ("rollspeed", "pitchspeed", "yawspeed")
