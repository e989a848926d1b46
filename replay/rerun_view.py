"""A rerun recording (``.rrd``) of a :class:`~replay.flightlog.FlightLog`: the only rerun importer.

Every logged numeric signal goes in as a column (``send_columns``, never row by row) on the
``vehicle_time`` timeline: the log's streams under ``/log/<stream>/<field>``, and the
Figure 9 signals of each axis under ``/<axis>/angle``, ``/<axis>/rate`` and ``/<axis>/pwm``
(actual and expected, the paper's colours). The default blueprint stacks the same three panels
as Figure 9 for the chosen axis; the other axes and the raw streams are one click away.
Step starts are logged as text events on ``/events/steps``.
"""

from __future__ import annotations

import os
import sys
import uuid
from pathlib import Path
from typing import Any

import numpy as np

from replay.errors import LogWriteError
from replay.figures import ACTUAL_COLOR, EXPECTED_COLOR
from replay.flightlog import AXES, FlightLog, FloatArray
from replay.steps import find_steps

TIMELINE = "vehicle_time"
APPLICATION_ID = "coaxgcs_replay"


def _rgb(hex_color: str) -> list[int]:
    return [int(hex_color[k : k + 2], 16) for k in (1, 3, 5)]


def _entity(name: str) -> str:
    """A stream or field name as one rerun path part (no slashes, no spaces)."""
    return "_".join(p for p in name.replace("/", " ").replace(".", "_").split() if p)


def _send(rec: Any, path: str, t: FloatArray, values: FloatArray) -> bool:
    import rerun as rr

    ok = np.isfinite(values) & np.isfinite(t)
    if not ok.any():
        return False
    rr.send_columns(
        path,
        indexes=[rr.TimeColumn(TIMELINE, duration=t[ok])],
        columns=rr.Scalars.columns(scalars=values[ok]),
        recording=rec,
    )
    return True


def _series_style(rec: Any, path: str, color: str, name: str, dashed: bool = False) -> None:
    import rerun as rr

    # A dashed line style is not offered by SeriesLines; expected values get a thinner line.
    rr.log(
        path,
        rr.SeriesLines(colors=[_rgb(color)], names=[name], widths=[1.0 if dashed else 2.0]),
        static=True,
        recording=rec,
    )


def _figure9_entities(rec: Any, log: FlightLog) -> list[str]:
    written: list[str] = []
    t = log.t_s
    for i, axis in enumerate(AXES):
        ref, ref_name = log.step_reference(axis)
        rate_exp, rate_name = log.expected_rate(axis)
        panels = (
            ("angle", log.angle_rad[:, i], ref, f"{axis} (rad)", ref_name),
            ("rate", log.rate_rad_s[:, i], rate_exp, f"{axis} rate (rad/s)", rate_name),
            ("pwm", log.pwm_us[:, i], log.expected_pwm_us[:, i], "PWM (µs)", "expected PWM"),
        )
        for panel, actual, expected, actual_name, expected_name in panels:
            for kind, values, color, name in (
                ("actual", actual, ACTUAL_COLOR, actual_name),
                ("expected", expected, EXPECTED_COLOR, expected_name),
            ):
                path = f"/{axis}/{panel}/{kind}"
                if _send(rec, path, t, values):
                    _series_style(rec, path, color, name, dashed=kind == "expected")
                    written.append(path)
    return written


def _stream_entities(rec: Any, log: FlightLog) -> list[str]:
    written: list[str] = []
    for stream in log.streams.values():
        for field, values in stream.columns.items():
            path = f"/log/{_entity(stream.name)}/{_entity(field)}"
            if values.shape == stream.t_s.shape and _send(rec, path, stream.t_s, values):
                written.append(path)
    return written


def _step_events(rec: Any, log: FlightLog) -> None:
    import rerun as rr

    texts: list[str] = []
    times: list[float] = []
    for axis in AXES:
        for s in find_steps(log, axis):
            times.append(s.start_s)
            texts.append(f"{axis} step {s.initial_rad:+.3f} -> {s.final_rad:+.3f} rad")
    if times:
        rr.send_columns(
            "/events/steps",
            indexes=[rr.TimeColumn(TIMELINE, duration=np.asarray(times))],
            columns=rr.TextLog.columns(text=texts),
            recording=rec,
        )


def blueprint(axis: str = "roll") -> Any:
    """Figure 9's three panels for ``axis``, stacked, sharing the time axis."""
    import rerun.blueprint as rrb

    return rrb.Blueprint(
        rrb.Vertical(
            rrb.TimeSeriesView(origin=f"/{axis}/angle", name=f"(a) {axis} angle"),
            rrb.TimeSeriesView(origin=f"/{axis}/rate", name=f"(b) {axis} rate"),
            rrb.TimeSeriesView(origin=f"/{axis}/pwm", name=f"(c) {axis} PWM"),
        ),
        collapse_panels=False,
    )


def write_rrd(log: FlightLog, path: Path | str, axis: str = "roll") -> list[str]:
    """Write ``log`` to the rerun recording ``path``; returns the scalar entity paths written."""
    import rerun as rr

    p = Path(path)
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise LogWriteError(p, f"cannot create the folder: {exc.strerror}") from None
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=uuid.uuid4(), send_properties=False)
    if not rr.is_enabled(recording=rec):
        raise LogWriteError(p, "rerun logging is switched off (RERUN=off in the environment)")
    try:
        rec.save(p, default_blueprint=blueprint(axis))
    except Exception as exc:  # rerun raises its own error types for I/O
        raise LogWriteError(p, f"cannot write rerun recording: {exc}") from None
    written = _figure9_entities(rec, log) + _stream_entities(rec, log)
    _step_events(rec, log)
    rec.flush()
    rec.disconnect()
    return written


def display_available() -> bool:
    """True where a viewer window can open (an X11 or Wayland display, or macOS/Windows)."""
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def spawn_viewer(rrd_path: Path | str) -> bool:
    """Open the rerun viewer on ``rrd_path`` where a display exists; False (and no wait) else."""
    if not display_available():
        return False
    import subprocess

    # The viewer reads the file itself; binding to loopback only keeps it off the network.
    subprocess.Popen(
        [sys.executable, "-m", "rerun", "--bind", "127.0.0.1", str(rrd_path)],
        start_new_session=True,
    )
    return True
