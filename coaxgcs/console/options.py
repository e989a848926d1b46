"""How the console is configured: what it connects to, records, flies with, and how it safes.

:class:`EngineOptions` is built once at the edge (the ``tui`` command, a test, the benchmark)
from validated configuration and handed to the :class:`~coaxgcs.console.engine.Engine`; it is
pickled to the engine's own process as it is.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from coaxgcs.config import CONFIG_DIR, load_airframe, load_controller
from controller.params import Airframe, ControllerConfig

CARD_DIR = CONFIG_DIR / "cards"


@dataclass(frozen=True)
class EngineOptions:
    """How the console connects and records."""

    connect: str | None = None  # None: start the built-in SITL on a free loopback port
    card_path: Path | None = None
    signing_key_path: Path | None = None
    log_dir: Path = Path("logs")
    telemetry_hz: float = 100.0
    link_timeout_s: float = 3.0
    sitl_speedup: float = 1.0
    #: Abort outside a card: "disarm" (hold, then disarm) or "hold". None: disarm on the
    #: built-in SITL, hold on a real vehicle (which may be in the air).
    abort_action: str | None = None
    figures: bool = True
    plot_window_s: float = 10.0
    #: Safing outside a card: how long HOLD/DISARM are re-sent, unconfirmed, before the console
    #: says the vehicle's state is unknown (s).
    safing_give_up_s: float = 30.0
    #: The airframe and controller configuration cards are flown and gains uploaded with
    #: (validated where they were read; the defaults are the repository's configs).
    airframe: Airframe = field(default_factory=load_airframe)
    controller: ControllerConfig = field(default_factory=load_controller)
    #: Where the card screen lists cards from.
    card_dir: Path = CARD_DIR
