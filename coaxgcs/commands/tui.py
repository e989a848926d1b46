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
    """Run the console: its splash first, within a second, then the engine, link and SITL
    (:func:`coaxgcs.ui.launch.run_console`: the configuration is loaded and validated behind
    the splash, before anything flies; a bad ``--connect`` is refused before anything starts).
    """
    from coaxgcs.ui.launch import run_console

    return run_console(args)
