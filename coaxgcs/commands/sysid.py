"""``coaxgcs sysid``: inertia, actuator lag and delay per axis from a flight log's maneuvers.

The analysis is :mod:`replay.sysid`; this shell reads the log and the airframe, writes the
figures, the CSV and (``--write-airframe``) a copy of the airframe with the identified values,
edited in its text so its comments and every other value stay as they were.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from coaxgcs.commands import argtypes
from coaxgcs.errors import ConfigError, LogError

HELP = "System identification from a flight log: inertia, actuator lag, delay; Bode plots"

AXIS_CHOICES = ("roll", "pitch", "yaw", "all")


def _window(text: str) -> tuple[float, float]:
    parts = text.split(":")
    try:
        t0, t1 = (float(parts[0]), float(parts[1])) if len(parts) == 2 else (math.nan, math.nan)
    except ValueError:
        t0 = t1 = math.nan
    if not (math.isfinite(t0) and math.isfinite(t1) and 0 <= t0 < t1):
        raise argparse.ArgumentTypeError(
            f"expected T0:T1 in seconds with 0 <= T0 < T1, got {text!r}"
        )
    return t0, t1


_segment = argtypes.whole_number(0, "a maneuver index >= 0")


def configure(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``coaxgcs sysid``."""
    parser.add_argument(
        "log", type=Path, metavar="LOG", help="flight log (.mcap, .tlog, .bin, .ulg)"
    )
    parser.add_argument("--axis", choices=AXIS_CHOICES, default="all", help="axis (default: all)")
    parser.add_argument(
        "--segment", type=_segment, metavar="N", help="only the card's maneuver N of the axis"
    )
    parser.add_argument(
        "--window", type=_window, metavar="T0:T1", help="identify from this time window (s)"
    )
    parser.add_argument(
        "--input",
        choices=("auto", "torque", "rate"),
        default="auto",
        help="torque (PWM through the PWM map), rate (commanded rate) or auto",
    )
    parser.add_argument(
        "--airframe",
        type=Path,
        help="airframe TOML: PWM map when the log has none, and the base of --write-airframe "
        "(default: configs/airframe.toml)",
    )
    parser.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder")
    parser.add_argument(
        "--format",
        type=argtypes.figure_formats,
        default=["png", "svg", "pdf"],
        help="figure formats",
    )
    parser.add_argument("--json", action="store_true", help="print only the estimates as JSON")
    parser.add_argument(
        "--write-airframe",
        type=Path,
        metavar="FILE",
        help="write a copy of the airframe with the identified inertia and actuator lag",
    )
    parser.add_argument(
        "--pwm-channels", type=argtypes.servo_channels, default=(1, 2, 3), metavar="R,P,Y",
        help="servo outputs (1-based) of roll, pitch and yaw (default: 1,2,3)",
    )  # fmt: skip


def run(args: argparse.Namespace) -> int:
    """Identify each asked axis, write figures and CSV, print a table or JSON."""
    from replay.errors import ReplayError

    if args.window is not None and args.segment is not None:
        print("coaxgcs sysid: error: --window and --segment exclude each other", file=sys.stderr)
        return 2
    try:
        return _run(args)
    except ReplayError as exc:
        raise LogError(str(exc)) from None


def _estimates(res: Any) -> dict[str, Any]:
    from replay.sysid.model import PARAM_NAMES

    names = PARAM_NAMES[res.fit.kind]
    return {
        "axis": res.axis,
        "input": res.input_kind,
        "input_source": res.input_source,
        "model": "exp(-s tau)/(J s (T s + 1))" if res.fit.kind == "torque"
        else "K exp(-s tau)/(T s + 1)",
        "segments": list(res.response.segments_used),
        "estimates": {
            n: {"value": v, "std": s}
            for n, v, s in zip(names, res.fit.params, res.fit.std, strict=True)
        },
        "uncertainty": res.fit.uncertainty,
        "band_hz": list(res.fit.band_hz),
        "band_points": res.fit.points,
        "window_s": res.response.window_s,
        "cost": res.fit.cost,
        "vaf_pct": res.vaf_pct,
        "segment_vaf_pct": {c.segment: c.vaf_pct for c in res.checks},
        "notes": list(res.notes),
    }  # fmt: skip


def _row(res: Any) -> str:
    g, lag, delay = res.fit.params
    sg, sl, sd = res.fit.std
    gain = f"J {g:.4g} ± {sg:.2g} kg·m²" if res.fit.kind == "torque" else f"K {g:.3g} ± {sg:.2g}"
    lo, hi = res.fit.band_hz
    return (
        f"{res.axis:<5}  {gain:<26}  T {lag * 1e3:5.1f} ± {sl * 1e3:4.1f} ms  "
        f"τ {delay * 1e3:5.1f} ± {sd * 1e3:4.1f} ms  band {lo:.1f}-{hi:.1f} Hz  "
        f"cost {res.fit.cost:6.1f}  VAF {res.vaf_pct:5.1f} %"
    )


def _run(args: argparse.Namespace) -> int:
    from coaxgcs.config import CONFIG_DIR, load_airframe
    from replay import log as replay_log
    from replay.sysid import PwmMap, SysidError, identify
    from replay.sysid.figures import write_figures, write_response_csv

    info: Callable[[str], None] = (
        (lambda s: print(s, file=sys.stderr)) if args.json else (lambda s: print(s))
    )
    airframe_path = args.airframe or CONFIG_DIR / "airframe.toml"
    airframe = load_airframe(airframe_path)
    fallback = PwmMap(airframe.pwm.neutral_us, airframe.pwm.us_per_Nm, str(airframe_path))
    flight = replay_log.load(args.log, pwm_channels=args.pwm_channels)
    for w in flight.warnings:
        print(f"warning: {w}", file=sys.stderr)
    axes = ("roll", "pitch", "yaw") if args.axis == "all" else (args.axis,)
    results = []
    failures = []
    for axis in axes:
        try:
            res = identify(
                flight, axis, segment=args.segment, window=args.window,
                input_kind=args.input, pwm_map=fallback, pwm_channels=args.pwm_channels,
            )  # fmt: skip
        except SysidError as exc:
            if len(axes) == 1:
                raise
            failures.append(f"{axis}: {exc}")
            print(f"warning: {axis} not identified: {exc}", file=sys.stderr)
            continue
        results.append(res)
    if not results:
        raise LogError(f"{args.log}: no axis identified ({'; '.join(failures)})")
    stem = args.log.stem
    written = []
    for res in results:
        written += write_figures(res, args.out, stem, args.format)
        written.append(write_response_csv(res, args.out / f"{stem}_sysid_{res.axis}.csv"))
    if not args.json:
        info(f"{args.log} ({flight.source}, {flight.duration_s:.1f} s at {flight.rate_hz:.0f} Hz)")
        for res in results:
            info(_row(res))
            info(f"       {res.input_source}; {res.fit.uncertainty}; "
                 f"segments {', '.join(res.response.segments_used)}")  # fmt: skip
            for note in res.notes:
                info(f"       note: {note}")
    info("wrote " + ", ".join(str(p) for p in written))
    doc: dict[str, Any] = {"log": str(args.log), "axes": [_estimates(r) for r in results]}
    if failures:
        doc["not_identified"] = failures
    if args.write_airframe is not None:
        changes = write_airframe(airframe_path, args.write_airframe, results)
        info(f"wrote {args.write_airframe}: " + ("; ".join(changes) if changes else "no change"))
        doc["airframe"] = {"path": str(args.write_airframe), "changes": changes}
    if args.json:
        sys.stdout.write(json.dumps(doc) + "\n")
    return 0


_INERTIA = re.compile(r"^(\s*inertia_kg_m2\s*=\s*\[)([^\]]*)(\].*)$", re.M)
_LAG = re.compile(r"^(\s*time_constant_s\s*=\s*)([^\s#]+)(.*)$", re.M)


def _fmt(v: float) -> str:
    return f"{v:.4g}"


def write_airframe(source: Path, dest: Path, results: list[Any]) -> list[str]:
    """Copy ``source`` to ``dest`` with the identified inertia per axis and the actuator lag
    (the mean over the axes, weighted by inverse variance); returns what changed, one line each.

    Only the torque model identifies the airframe. The delay is reported but not written: the
    airframe has no delay field. The copy is loaded again, so a bad result is refused there.
    """
    from coaxgcs.config import load_airframe
    from replay.flightlog import axis_index

    try:
        text = source.read_text()
    except OSError as exc:
        raise ConfigError(source, None, f"cannot read: {exc.strerror}") from None
    torque = [r for r in results if r.fit.kind == "torque"]
    changes: list[str] = []
    m = _INERTIA.search(text)
    if torque and m is None:
        raise ConfigError(source, "rigid_body.inertia_kg_m2", "not found as one line [a, b, c]")
    if m is not None and torque:
        values = [v.strip() for v in m.group(2).split(",")]
        for r in torque:
            i = axis_index(r.axis)
            new = _fmt(r.fit.params[0])
            changes.append(f"rigid_body.inertia_kg_m2[{i}] ({r.axis}): {values[i]} -> {new}")
            values[i] = new
        text = text[: m.start()] + m.group(1) + ", ".join(values) + m.group(3) + text[m.end() :]
    if torque:
        weights = [1.0 / max(r.fit.std[1], 1e-6) ** 2 for r in torque]
        lag = sum(w * r.fit.params[1] for w, r in zip(weights, torque, strict=True)) / sum(weights)
        m = _LAG.search(text)
        if m is None:
            raise ConfigError(source, "actuator.time_constant_s", "not found")
        new = _fmt(lag)
        changes.append(f"actuator.time_constant_s: {m.group(2)} -> {new} (mean of "
                       f"{', '.join(r.axis for r in torque)})")  # fmt: skip
        text = text[: m.start()] + m.group(1) + new + m.group(3) + text[m.end() :]
        delays = ", ".join(f"{r.axis} {r.fit.params[2] * 1e3:.1f} ms" for r in torque)
        changes.append(f"delay not written (the airframe has no delay field): {delays}")
    rate = [r for r in results if r.fit.kind != "torque"]
    for r in rate:
        changes.append(f"{r.axis}: rate-loop model (gain {r.fit.params[0]:.3g}, lag "
                       f"{r.fit.params[1] * 1e3:.1f} ms, delay {r.fit.params[2] * 1e3:.1f} ms) "
                       "not written: the airframe has no rate-loop fields")  # fmt: skip
    try:
        dest.parent.mkdir(parents=True, exist_ok=True)
        dest.write_text(text)
    except OSError as exc:
        raise LogError(f"{dest}: cannot write: {exc.strerror}") from None
    load_airframe(dest)
    return changes
