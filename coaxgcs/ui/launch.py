"""``coaxgcs tui`` with its first paint first: the splash within a second, then everything else.

:func:`run_console` checks the connection string (a bad one is refused before anything
starts), then runs the console at once over a
:class:`~coaxgcs.console.starting.StartingEngine` that loads and validates the configuration
and starts the engine's process in a thread. A configuration error is shown on the splash
and raised again once the console closes (exit 1, one line), before anything has flown.
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from coaxgcs.console.remote import RemoteEngine


def build_engine(args: argparse.Namespace) -> RemoteEngine:
    """Load and validate the configuration, start the engine's process (returns at once)."""
    from coaxgcs.config import load_airframe, load_controller
    from coaxgcs.console.options import EngineOptions
    from coaxgcs.console.remote import RemoteEngine

    airframe, controller = load_airframe(), load_controller()
    options = EngineOptions(
        connect=args.connect,
        card_path=args.card,
        signing_key_path=args.signing_key,
        log_dir=args.log_dir,
        telemetry_hz=args.rate,
        airframe=airframe,
        controller=controller,
    )
    return RemoteEngine(options).start()


def run_console(args: argparse.Namespace) -> int:
    """The console for ``coaxgcs tui`` arguments (``connect``, ``card``, ``signing_key``,
    ``log_dir``, ``rate``); its exit code."""
    from coaxgcs.console.starting import StartingEngine
    from coaxgcs.console.startup import ENGINE_PROCESS_STEP, engine_steps
    from coaxgcs.link.transport import parse_connection
    from coaxgcs.ui.app import ConsoleApp

    if args.connect is not None:
        parse_connection(args.connect)  # a bad string is refused before anything starts
    log_dir = Path(args.log_dir)
    log_dir.mkdir(parents=True, exist_ok=True)
    logging.basicConfig(
        filename=log_dir / "console.log",
        level=logging.INFO,
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
    )
    steps = [ENGINE_PROCESS_STEP, *engine_steps(args.connect, log_dir)]
    source = StartingEngine(lambda: build_engine(args), steps, log_dir)
    try:
        # The build (configuration, engine process) begins once the splash is drawn.
        code = ConsoleApp(source, on_first_paint=source.start, stop_signals=True).run()
    finally:
        source.close()
    source.raise_failure()
    return int(code or 0)
