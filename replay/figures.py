"""The paper's Figure 9 from a :class:`~replay.flightlog.FlightLog`, and its data as CSV.

Three stacked panels sharing the time axis, for one axis (roll by default): (a) the angle and
its reference, (b) the body rate and the expected rate, (c) the servo PWM and its expected
value. As in the paper, actual values are green and expectations blue (dashed here, so the two
stay apart in grey-scale print). Step starts are dotted vertical lines, link gaps grey bands.
Matplotlib's object API is used (no pyplot), so nothing depends on a display or global state.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from replay.errors import LogWriteError
from replay.flightlog import FlightLog, FloatArray, axis_index
from replay.steps import Step, find_steps

#: Figure units: the factor from radians.
UNITS = {"deg": 180.0 / np.pi, "rad": 1.0}
ACTUAL_COLOR = "#2ca02c"  # green, the paper's actual values
EXPECTED_COLOR = "#1f77b4"  # blue, the paper's expectations
FORMATS: tuple[str, ...] = ("png", "pdf", "svg")
DPI = 300

_RATE_SYMBOL = {"roll": "p", "pitch": "q", "yaw": "r"}


def figure9_columns(log: FlightLog, axis: str = "roll") -> dict[str, FloatArray]:
    """The plotted data, by CSV column name (units in the names)."""
    i = axis_index(axis)
    ref, _ = log.step_reference(axis)
    expected_rate, _ = log.expected_rate(axis)
    return {
        "t_s": log.t_s,
        f"{axis}_rad": log.angle_rad[:, i],
        f"{axis}_reference_rad": ref,
        f"{axis}_rate_rad_s": log.rate_rad_s[:, i],
        f"{axis}_expected_rate_rad_s": expected_rate,
        f"{axis}_pwm_us": log.pwm_us[:, i],
        f"{axis}_expected_pwm_us": log.expected_pwm_us[:, i],
    }


def _break_at_gaps(log: FlightLog, cols: dict[str, FloatArray]) -> dict[str, FloatArray]:
    """The columns with a NaN row after each gap's last sample, so lines do not bridge it."""
    if not log.gaps:
        return cols
    at = np.searchsorted(log.t_s, [g.start_s for g in log.gaps], side="right")
    out = {k: np.insert(v, at, np.nan) for k, v in cols.items() if k != "t_s"}
    out["t_s"] = np.insert(log.t_s, at, [g.start_s for g in log.gaps])
    return out


def _decorate(ax: Axes, log: FlightLog, step_starts: Sequence[float]) -> None:
    for k, s in enumerate(step_starts):
        ax.axvline(s, color="0.45", lw=0.8, ls=":", label="step start" if k == 0 else None)
    for k, g in enumerate(log.gaps):
        ax.axvspan(g.start_s, g.end_s, color="0.85", lw=0, label="link gap" if k == 0 else None)
    for k, (t_s, why) in enumerate(log.aborts):
        label = f"abort: {why[:40]}" if k == 0 else None
        ax.axvline(t_s, color="#d62728", lw=1.4, ls="-", label=label)
    ax.grid(True, lw=0.3, alpha=0.6)


def _plot_pair(
    ax: Axes,
    t: FloatArray,
    actual: FloatArray,
    expected: FloatArray,
    actual_label: str,
    expected_label: str,
) -> None:
    ax.plot(t, actual, color=ACTUAL_COLOR, lw=1.2, label=actual_label)
    if np.isfinite(expected).any():
        ax.plot(t, expected, color=EXPECTED_COLOR, lw=1.2, ls="--", label=expected_label)
    else:
        ax.plot([], [], color=EXPECTED_COLOR, ls="--", label=f"{expected_label} (not in log)")


def figure9(
    log: FlightLog,
    axis: str = "roll",
    steps: Sequence[Step] | None = None,
    units: str = "deg",
) -> Figure:
    """The three-panel figure for ``axis`` (not yet written anywhere); ``steps`` are the ones
    the table shows (found with the default detection when not given); angles and rates in
    ``units`` ("deg", as the console shows them, or "rad")."""
    if units not in UNITS:
        raise ValueError(f"unknown units {units!r}; expected {' or '.join(UNITS)}")
    i = axis_index(axis)
    cols = dict(_break_at_gaps(log, figure9_columns(log, axis)))
    scale = UNITS[units]
    for name in list(cols):
        if name.endswith("_rad") or name.endswith("_rad_s"):
            cols[name] = cols[name] * scale
    t = cols["t_s"]
    _, ref_name = log.step_reference(axis)
    _, rate_name = log.expected_rate(axis)
    starts = [s.start_s for s in (find_steps(log, axis) if steps is None else steps)]

    fig = Figure(figsize=(8.5, 7.5), layout="constrained")
    axes = fig.subplots(3, 1, sharex=True)
    a, b, c = axes
    _plot_pair(a, t, cols[f"{axis}_rad"], cols[f"{axis}_reference_rad"], f"{axis}", f"{ref_name}")
    a.set_ylabel(f"{axis} ({units})")
    a.set_title(f"(a) {axis} angle", loc="left", fontsize=10)
    sym = _RATE_SYMBOL[axis]
    _plot_pair(
        b,
        t,
        cols[f"{axis}_rate_rad_s"],
        cols[f"{axis}_expected_rate_rad_s"],
        f"{axis} rate {sym}",
        f"expected ({rate_name})",
    )
    b.set_ylabel(f"{sym} ({units}/s)")
    b.set_title(f"(b) {axis} rate", loc="left", fontsize=10)
    _plot_pair(c, t, cols[f"{axis}_pwm_us"], cols[f"{axis}_expected_pwm_us"], "PWM", "expected PWM")
    if log.pwm_neutral_source is not None:
        # Only where the log says what the vehicle's neutral is (not a guess).
        c.axhline(
            log.pwm_neutral_us[i],
            color="0.6",
            lw=0.6,
            label=f"neutral {log.pwm_neutral_us[i]:g} µs ({log.pwm_neutral_source})",
        )
    c.set_ylabel("PWM (µs)")
    c.set_title(f"(c) {axis} PWM output", loc="left", fontsize=10)
    c.set_xlabel(f"time (s, {log.time_axis})")
    for ax in axes:
        _decorate(ax, log, starts)
        # Beside the plot, never over the data.
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, borderaxespad=0.0)
    fig.suptitle(f"{log.path.name}: {axis} channel", fontsize=11)
    return fig


def write_csv(log: FlightLog, path: Path, axis: str = "roll") -> Path:
    """The Figure 9 data as CSV (header row of column names, NaN where a value is missing)."""
    cols = figure9_columns(log, axis)
    data = np.column_stack(list(cols.values()))
    try:
        np.savetxt(path, data, delimiter=",", header=",".join(cols), comments="", fmt="%.9g")
    except OSError as exc:
        raise LogWriteError(path, f"cannot write CSV: {exc.strerror}") from None
    return path


def write_figure9(
    log: FlightLog,
    out_dir: Path | str,
    formats: Sequence[str] = FORMATS,
    *,
    axis: str = "roll",
    csv: bool = True,
    stem: str | None = None,
    steps: Sequence[Step] | None = None,
    units: str = "deg",
) -> list[Path]:
    """Write Figure 9 of ``log`` into ``out_dir`` as each of ``formats`` (png at 300 dpi, pdf,
    svg) and, with ``csv``, its data; returns the paths written.

    Files are named ``<stem>_figure9_<axis>.<ext>``, ``stem`` defaulting to the log's name.
    """
    bad = [f for f in formats if f not in FORMATS]
    if bad:
        raise ValueError(f"unknown figure format {bad[0]!r}; expected {', '.join(FORMATS)}")
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise LogWriteError(out, f"cannot create the output folder: {exc.strerror}") from None
    base = f"{stem or log.path.stem}_figure9_{axis}"
    fig = figure9(log, axis, steps, units)
    written: list[Path] = []
    for fmt in formats:
        p = out / f"{base}.{fmt}"
        try:
            fig.savefig(p, format=fmt, dpi=DPI)
        except OSError as exc:
            raise LogWriteError(p, f"cannot write figure: {exc.strerror}") from None
        written.append(p)
    if csv:
        written.append(write_csv(log, out / f"{base}.csv", axis))
    return written
