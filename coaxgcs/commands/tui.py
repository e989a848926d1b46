"""``coaxgcs tui`` (also plain ``coaxgcs [OPTIONS]``): the keyboard-driven flight-test console.

Without ``--connect`` it starts the built-in SITL on a free loopback port and connects to it,
so ``coaxgcs`` alone is a complete demo.
"""

from __future__ import annotations

import argparse
from pathlib import Path

HELP = "the flight-test console (Textual TUI); with no --connect it flies the built-in SITL"


def configure(parser: argparse.ArgumentParser) -> None:
    """The sub-command's arguments."""
    from coaxgcs.commands.argtypes import rate_hz

    parser.add_argument(
        "--connect",
        default=None,
        help="udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT or DEV[,BAUD] "
        "(default: start the built-in SITL on loopback)",
    )
    parser.add_argument("--card", type=Path, default=None, help="card TOML to preselect")
    parser.add_argument(
        "--signing-key",
        type=Path,
        default=None,
        help="MAVLink 2 signing key file (64 hex digits or a passphrase)",
    )
    parser.add_argument(
        "--log-dir",
        type=Path,
        default=Path("logs"),
        help="where the MCAP logs, figures and console.log go (default logs/)",
    )
    parser.add_argument(
        "--rate",
        type=rate_hz,
        default=100.0,
        help="ATTITUDE and SERVO_OUTPUT_RAW rate to ask for, Hz, > 0 and <= 1000 (default 100)",
    )


def run(args: argparse.Namespace) -> int:
    """Start the engine, run the console, close everything."""
    import logging

    from coaxgcs.config import load_airframe, load_controller
    from coaxgcs.console.engine import EngineOptions
    from coaxgcs.console.remote import RemoteEngine
    from coaxgcs.link.transport import parse_connection
    from coaxgcs.ui.app import ConsoleApp

    if args.connect is not None:
        parse_connection(args.connect)  # a bad string is refused before anything starts
    # The console is handed its configuration, validated here before anything starts.
    airframe, controller = load_airframe(), load_controller()
    args.log_dir.mkdir(parents=True, exist_ok=True)
    logging.basicConfig(
        filename=args.log_dir / "console.log",
        level=logging.INFO,
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
    )
    # The engine (link, recorder, SITL, card runs) in its own process: the UI never holds the
    # GIL the off-board loop needs (see coaxgcs.console.remote).
    engine = RemoteEngine(
        EngineOptions(
            connect=args.connect,
            card_path=args.card,
            signing_key_path=args.signing_key,
            log_dir=args.log_dir,
            telemetry_hz=args.rate,
            airframe=airframe,
            controller=controller,
        )
    )
    try:
        engine.start()
        code = ConsoleApp(engine).run()
    finally:
        engine.close()
    return int(code or 0)
