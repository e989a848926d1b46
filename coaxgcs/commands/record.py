"""``coaxgcs record``: record any MAVLink vehicle's telemetry to a crash-safe MCAP file."""

from __future__ import annotations

import argparse
import signal
import sys
import threading
import time
from types import FrameType
from typing import Any

HELP = "record a vehicle's telemetry (any MAVLink vehicle) to an MCAP log"


def configure(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``record``."""
    from coaxgcs.commands.argtypes import message_rate, number
    from coaxgcs.commands.link_options import add_link_arguments

    add_link_arguments(parser)
    parser.add_argument("--log", required=True, metavar="FILE", help="MCAP file to write")
    parser.add_argument(
        "--duration",
        type=number(0.0, unit="s"),
        metavar="S",
        help="stop after S seconds, finite and > 0 (default: until Ctrl-C)",
    )
    parser.add_argument(
        "--rate",
        action="append",
        type=message_rate,
        metavar="MSG=HZ",
        help="message interval to request, repeatable (default ATTITUDE=100 SERVO_OUTPUT_RAW=100)",
    )
    parser.add_argument(
        "--no-params", action="store_true", help="skip the parameter snapshot at the start"
    )
    parser.add_argument("--quiet", action="store_true", help="no live status line")


def _human_bytes(n: int) -> str:
    for unit in ("B", "kB", "MB", "GB"):
        if n < 1000 or unit == "GB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1000  # type: ignore[assignment]
    return str(n)


def run(args: argparse.Namespace) -> int:
    """Record until ``--duration`` passes, Ctrl-C or SIGTERM; the file is finished cleanly."""
    from coaxgcs.commands.link_options import parse_rates

    rates = parse_rates(args.rate)
    stop = threading.Event()

    def on_term(_sig: int, _frame: FrameType | None) -> None:
        stop.set()

    previous_handler = signal.signal(signal.SIGTERM, on_term)
    try:
        return _record(args, rates, stop)
    finally:
        signal.signal(signal.SIGTERM, previous_handler)


def _record(args: argparse.Namespace, rates: dict[str, float] | None, stop: Any) -> int:
    from coaxgcs.commands.link_options import open_link
    from coaxgcs.errors import ParameterError
    from coaxgcs.recorder.writer import Recorder

    recorder = Recorder(args.log)
    try:
        runner = open_link(args, recorder=recorder, intervals_hz=rates)
    except BaseException:
        recorder.close()
        recorder.path.unlink(missing_ok=True)  # no vehicle, nothing recorded: leave no file
        raise
    try:
        vehicle = runner.vehicle
        assert vehicle is not None
        print(
            f"recording {args.connect} -> {args.log}: vehicle {vehicle.system_id}/"
            f"{vehicle.component_id} type {vehicle.mav_type} autopilot {vehicle.autopilot}",
            file=sys.stderr,
        )
        if not args.no_params:
            link = runner

            def snapshot() -> None:
                try:
                    link.pull_params(timeout_s=120.0)
                except ParameterError as exc:  # recording goes on without the snapshot
                    print(f"\nparameter snapshot failed: {exc}", file=sys.stderr)

            threading.Thread(target=snapshot, name="param-snapshot", daemon=True).start()
        _record_loop(runner, recorder, args, stop)
    except KeyboardInterrupt:
        pass
    finally:
        runner.close()
        stats = recorder.close()
    print(
        f"\n{args.log}: {stats.written} messages, {_human_bytes(stats.bytes_written)}, "
        f"{stats.dropped} dropped",
        file=sys.stderr,
    )
    return 0


def _record_loop(runner: Any, recorder: Any, args: argparse.Namespace, stop: Any) -> None:
    start = time.monotonic()
    tty = sys.stderr.isatty()
    next_line = 0.0
    while not stop.is_set():
        elapsed = time.monotonic() - start
        if args.duration is not None and elapsed >= args.duration:
            return
        if not args.quiet and elapsed >= next_line:
            stats = recorder.stats()
            line = (
                f"{elapsed:6.1f}s {runner.health().status_line()} | log "
                f"{_human_bytes(stats.bytes_written)} {stats.written} msgs {stats.dropped} dropped"
            )
            # On a terminal one line is rewritten in place; into a file, one line per 2 s.
            print(f"\r{line}\x1b[K" if tty else line, end="" if tty else "\n", file=sys.stderr)
            sys.stderr.flush()
            next_line = elapsed + (0.5 if tty else 2.0)
        stop.wait(0.1)
