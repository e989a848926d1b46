"""``coaxgcs demo``: the project's main job.

For now it runs the paper's first numerical study and prints its table (the same as
``coaxgcs sim configs/scenarios/paper-disturbance.toml``); a later issue turns it into the
Figure 9 flight test against the built-in SITL.
"""

from __future__ import annotations

import argparse
from pathlib import Path

HELP = "run the main demo (today: the paper's disturbance study, as `coaxgcs sim` prints it)"


def configure(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``coaxgcs demo``."""
    parser.add_argument("--plot", type=Path, metavar="DIR", help="also write the figures into DIR")


def run(args: argparse.Namespace) -> int:
    """Run ``configs/scenarios/paper-disturbance.toml`` and print its table."""
    from coaxgcs.commands import sim
    from coaxgcs.config import CONFIG_DIR

    sim_args = argparse.Namespace(
        scenario=CONFIG_DIR / "scenarios" / "paper-disturbance.toml", json=False, plot=args.plot
    )
    return sim.run(sim_args)
