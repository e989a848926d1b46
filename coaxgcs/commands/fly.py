"""``coaxgcs fly``: run a step card against a vehicle, headless, with a one-line live status."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from coaxgcs.session.card import AbortLimits

HELP = "fly a step card (off-board ESO+MPC or on-board) against a vehicle, and log it"


def configure(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``coaxgcs fly``."""
    parser.add_argument("--connect", required=True, metavar="URL",
                        help="connection string, e.g. udpin:127.0.0.1:14550, tcp:HOST:PORT, "
                             "/dev/ttyUSB0,57600")  # fmt: skip
    parser.add_argument("--card", required=True, type=Path, metavar="FILE",
                        help="the step card (TOML), e.g. configs/cards/figure9.toml")  # fmt: skip
    parser.add_argument("--mode", choices=("offboard", "onboard"),
                        help="override the card's mode")  # fmt: skip
    parser.add_argument("--autopilot", choices=("coaxgcs", "ardupilot", "px4"),
                        help="fly by this autopilot's profile (default: the vehicle's "
                             "HEARTBEAT)")  # fmt: skip
    parser.add_argument("--log", type=Path, metavar="FILE", help="write the MCAP log here")
    parser.add_argument("--signing-key", type=Path, metavar="FILE",
                        help="MAVLink 2 signing key file")  # fmt: skip
    parser.add_argument("--controller", type=Path, metavar="FILE",
                        help="controller config (default configs/controller.toml)")  # fmt: skip
    parser.add_argument("--airframe", type=Path, metavar="FILE",
                        help="airframe config (default configs/airframe.toml)")  # fmt: skip


def status_printer() -> Callable[[str], None]:
    """A callback that rewrites one status line on stderr (plain lines when not a terminal)."""
    tty = sys.stderr.isatty()
    last = [0.0]

    def show(line: str) -> None:
        import time

        if tty:
            sys.stderr.write("\r" + line[:160].ljust(160))
            sys.stderr.flush()
        elif time.monotonic() - last[0] >= 1.0:
            last[0] = time.monotonic()
            print(line, file=sys.stderr, flush=True)

    return show


def print_result(result: object, limits: AbortLimits | None = None) -> None:
    """Checks (after the card's ``limits``, saying which are defaults), per-step table and
    counters on stdout."""
    from coaxgcs.session.results import FlightResult, format_steps

    assert isinstance(result, FlightResult)
    if sys.stderr.isatty():
        sys.stderr.write("\n")
    if limits is not None:
        print(f"preflight limits: {limits.describe()}")
    for name, ok, detail in result.checks:
        print(f"preflight {name}: {'ok' if ok else 'FAILED'} ({detail})")
    if result.outcome == "preflight_failed":
        print("steps: none flown (preflight failed, nothing was armed)")
    elif result.steps:
        print(format_steps(result.steps))
    if result.counters:
        print("off-board loop: " + ", ".join(f"{k} {v}" for k, v in result.counters.items()))
    if result.safe_state:
        print(f"safe state: {result.safe_state}")
    print(f"{result.outcome}: {result.reason}")


#: Exit code when the vehicle did not confirm its safe state (HOLD, disarmed): go and look.
EXIT_SAFE_STATE_UNKNOWN = 3


def run(args: argparse.Namespace) -> int:
    """Load and validate everything, fly, print the results; non-zero on abort (1), or 3 when
    the vehicle never confirmed its safe state."""
    from coaxgcs.session.flight import fly, load_setup, raise_on_abort

    setup = load_setup(
        args.card,
        mode=args.mode,
        airframe_path=args.airframe,
        controller_path=args.controller,
        log_path=args.log,
        signing_key_path=args.signing_key,
        autopilot=args.autopilot,
    )
    result = fly(args.connect, setup, on_status=status_printer())
    print_result(result, setup.card.limits)
    if args.log is not None:
        print(f"log: {args.log}")
    if not result.safe_confirmed:
        print(f"error: {result.safe_state}", file=sys.stderr)
        return EXIT_SAFE_STATE_UNKNOWN
    raise_on_abort(result)
    return 0
