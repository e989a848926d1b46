"""``coaxgcs demo``: the project's main job, the paper's Figure 9 flight test against the SITL.

Starts the built-in SITL on a free loopback UDP port, flies ``configs/cards/figure9.toml``
off-board (the ESO + MPC on the ground station) with the fan disturbance along roll, writes the
MCAP log into ``--out``, prints the per-step results and writes Figure 9 (PNG, PDF, SVG and CSV)
from that log through ``replay``.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from coaxgcs.session.results import FlightResult

HELP = "fly the paper's Figure 9 roll steps off-board against the built-in SITL, log and plot"

#: The SITL's off-board timeout for the demo (its default is 100 ms): with a 50 ms control
#: period, 100 ms leaves a single period of margin, and a busy laptop stalls longer than that.
DEMO_OFFBOARD_TIMEOUT_MS = 300


def configure(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``coaxgcs demo``."""
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("."),
        metavar="DIR",
        help="folder for the log and the figures (default: the current folder)",
    )
    parser.add_argument(
        "--card", type=Path, metavar="FILE", help="another card instead of figure9.toml"
    )


def run_demo(
    out: Path, card: Path | None = None, on_status: Callable[[str], None] | None = None
) -> tuple[FlightResult, Path, list[Path]]:
    """Fly the demo; returns the result, the log's path and the Figure 9 files written."""
    from coaxgcs.config import CONFIG_DIR
    from coaxgcs.errors import CoaxgcsError
    from coaxgcs.session.flight import fly, load_setup
    from coaxgcs.sitl.launcher import SitlProcess

    card = card or CONFIG_DIR / "cards" / "figure9.toml"
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise CoaxgcsError(f"{out}: cannot create the output folder: {exc.strerror}") from None
    log = out / f"{card.stem}.mcap"
    setup = load_setup(card, mode="offboard", log_path=log, sitl=True)
    with tempfile.TemporaryDirectory(prefix="coaxgcs-demo-") as tmp:
        params = Path(tmp) / "sitl.parm"
        params.write_text(f"FS_OFFB_TO_MS {DEMO_OFFBOARD_TIMEOUT_MS}\n")
        print(f"starting the SITL; flying {card} off-board (log: {log})", flush=True)
        with SitlProcess("udpin:127.0.0.1:0", speedup=1.0, params_file=params) as sitl:
            result = fly(sitl.gcs_link, setup, on_status=on_status)
    return result, log, _figure9(log, out)


def run(args: argparse.Namespace) -> int:
    """Run the demo; non-zero (with the reason) when the card did not complete."""
    from coaxgcs.commands.fly import print_result, status_printer
    from coaxgcs.session.flight import raise_on_abort

    result, log, figures = run_demo(args.out, args.card, status_printer())
    print_result(result)
    print(f"log: {log}")
    for p in figures:
        print(f"figure 9: {p}")
    raise_on_abort(result)
    return 0


def _figure9(log: Path, out: Path) -> list[Path]:
    from replay.errors import ReplayError
    from replay.figures import write_figure9
    from replay.log import load

    try:
        return write_figure9(load(log), out, stem="demo")
    except ReplayError as exc:  # the flight's result stands; say why the figure is missing
        print(f"figure 9 not written: {exc}", file=sys.stderr)
        return []
