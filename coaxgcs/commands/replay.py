"""``coaxgcs replay``: Figure 9, per-step metrics, rerun recordings and run comparison from logs."""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from coaxgcs.commands import argtypes
from coaxgcs.errors import LogError

HELP = "Figure 9 and per-step metrics from flight logs (.mcap, .tlog, .bin, .ulg); compare runs"

#: Step-detection sizes and times: finite and > 0.
_positive = argtypes.number(0.0)


def configure(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``coaxgcs replay``."""
    parser.add_argument("logs", nargs="+", type=Path, metavar="LOG", help="log files to analyse")
    parser.add_argument(
        "--out", type=Path, default=Path("."), help="folder for the figures (default: .)"
    )
    parser.add_argument(
        "--format",
        type=argtypes.figure_formats,
        default=["png", "pdf", "svg"],
        help="figure formats, e.g. png,pdf,svg",
    )
    parser.add_argument(
        "--rerun", type=Path, metavar="FILE.rrd", help="also write a rerun recording"
    )
    parser.add_argument(
        "--spawn", action="store_true", help="open the rerun viewer (needs a display)"
    )
    parser.add_argument("--csv", action="store_true", help="also write the plotted data as CSV")
    parser.add_argument(
        "--axis", choices=("roll", "pitch", "yaw"), default="roll", help="axis to analyse"
    )
    parser.add_argument(
        "--compare", action="store_true", help="compare the logs' steps side by side"
    )
    parser.add_argument(
        "--json", action="store_true", help="print only the metrics as one JSON object"
    )
    parser.add_argument(
        "--pwm-channels",
        type=argtypes.servo_channels,
        default=(1, 2, 3),
        metavar="R,P,Y",
        help="servo outputs (1-based) of roll, pitch and yaw (default: 1,2,3)",
    )
    parser.add_argument(
        "--units",
        choices=("deg", "rad"),
        default="deg",
        help="angles in the table and figures (default: deg, as the console; JSON stays SI)",
    )
    parser.add_argument(
        "--min-step-deg",
        type=_positive,
        default=2.0,
        metavar="DEG",
        help="smallest reference change that counts as a step (default: 2)",
    )
    parser.add_argument(
        "--step-rise-s",
        type=_positive,
        default=0.3,
        metavar="S",
        help="a step's reference change is 90%% complete within this (default: 0.3)",
    )
    parser.add_argument(
        "--step-dwell-s",
        type=_positive,
        default=1.0,
        metavar="S",
        help="a step's new reference holds for at least this long (default: 1)",
    )


class _Progress:
    """A progress bar on stderr that appears only once reading has taken more than a second."""

    def __init__(self, label: str, delay_s: float = 1.0) -> None:
        self.label = label
        self.start = time.monotonic()
        self.delay_s = delay_s
        self.shown = False
        # The stderr of now: a reader may redirect sys.stderr while it calls us back.
        self.stream = sys.stderr

    def __call__(self, share: float) -> None:
        if time.monotonic() - self.start < self.delay_s:
            return
        self.shown = True
        width = 30
        filled = round(width * min(max(share, 0.0), 1.0))
        self.stream.write(
            f"\rreading {self.label} [{'#' * filled}{'.' * (width - filled)}] {share:4.0%}"
        )
        self.stream.flush()

    def done(self) -> None:
        if self.shown:
            self.stream.write("\n")


def _stems(paths: list[Path]) -> list[str]:
    """Output names per input: the file's stem, with its extension added where two inputs
    share a stem (``X.BIN`` and ``X.tlog`` must not write the same figure)."""
    stems = [p.stem for p in paths]
    out = []
    for p, stem in zip(paths, stems, strict=True):
        clash = stems.count(stem) > 1
        out.append(f"{stem}_{p.suffix.lstrip('.').lower()}" if clash and p.suffix else stem)
    # Same stem and extension in two folders: number them.
    seen: dict[str, int] = {}
    unique = []
    for stem in out:
        seen[stem] = seen.get(stem, 0) + 1
        unique.append(stem if out.count(stem) == 1 else f"{stem}_{seen[stem]}")
    return unique


def _rrd_path(base: Path, log_path: Path, many: bool) -> Path:
    return base.with_name(f"{base.stem}_{log_path.stem}{base.suffix or '.rrd'}") if many else base


def run(args: argparse.Namespace) -> int:
    """Analyse each log, write its figures (and rerun recording), print or JSON the metrics."""
    from replay.errors import ReplayError

    try:
        return _run(args)
    except ReplayError as exc:
        raise LogError(str(exc)) from None


def _run(args: argparse.Namespace) -> int:
    from replay import figures, log, metrics, report
    from replay.steps import StepDetection, find_steps, no_steps_reason

    info: Callable[[str], None] = (
        (lambda s: print(s, file=sys.stderr)) if args.json else (lambda s: print(s))
    )
    if args.compare and len(args.logs) < 2:
        raise LogError("--compare needs two or more logs")
    detection = StepDetection(
        min_step_rad=math.radians(args.min_step_deg),
        rise_s=args.step_rise_s,
        dwell_s=args.step_dwell_s,
    )
    loaded = []
    results: list[tuple[str, Any]] = []
    for path, stem in zip(args.logs, _stems(list(args.logs)), strict=True):
        bar = _Progress(path.name)
        try:
            flight = log.load(path, pwm_channels=args.pwm_channels, progress=bar)
        finally:
            bar.done()
        for w in flight.warnings:
            print(f"warning: {w}", file=sys.stderr)
        steps = find_steps(flight, args.axis, detection)
        ms = [metrics.step_metrics(flight, s) for s in steps]
        loaded.append(flight)
        results.append((str(path), ms))
        if not steps:
            reason = no_steps_reason(flight, args.axis, detection)
            print(f"{path}: no {args.axis} steps: {reason}", file=sys.stderr)
        written = figures.write_figure9(
            flight,
            args.out,
            args.format,
            axis=args.axis,
            csv=args.csv,
            stem=stem,
            steps=steps,
            units=args.units,
        )
        if not args.json:
            # An on-board log has no link: its gaps are the logger's.
            gaps = "logging" if flight.source in ("dataflash", "ulog") else "link"
            title = (
                f"{path} ({flight.source}, {flight.duration_s:.1f} s at {flight.rate_hz:.0f} Hz, "
                f"{len(flight.gaps)} {gaps} gaps, {flight.dropped_samples} dropped samples; "
                f"times in {flight.time_axis})"
            )
            info(report.table(ms, title=title, units=args.units))
        info("wrote " + ", ".join(str(p) for p in written))
        if args.rerun is not None:
            from replay import rerun_view

            rrd = _rrd_path(args.rerun, path, len(args.logs) > 1)
            rerun_view.write_rrd(flight, rrd, axis=args.axis)
            info(f"wrote {rrd}")
            if args.spawn and not rerun_view.spawn_viewer(rrd):
                print("no display: not opening the rerun viewer", file=sys.stderr)
    if args.compare:
        from replay import compare

        comp = compare.compare(loaded, args.axis, [ms for _path, ms in results])
        if not args.json:
            info(compare.table(comp))
        paths = compare.write_compare_figure(comp, args.out, args.format)
        info("wrote " + ", ".join(str(p) for p in paths))
    if args.json:
        axes = [f.time_axis for f in loaded]
        sys.stdout.write(json.dumps(report.logs_json(results, time_axes=axes)) + "\n")
    return 0
