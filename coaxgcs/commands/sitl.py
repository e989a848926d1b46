"""``coaxgcs sitl``: run the simulated coaxial drone as a MAVLink 2 vehicle.

Prints ``SERIAL /dev/pts/N`` (pty links only) and then ``SITL READY <link>`` on stdout once the
link is open and the vehicle is built, so launchers can wait for it.
"""

from __future__ import annotations

import argparse
import gc
import math
import signal
import sys
from pathlib import Path
from types import FrameType

from coaxgcs.errors import ConfigError

HELP = "run the SITL: a simulated coaxial drone with the on-board ESO+MPC, speaking MAVLink 2"


def configure(parser: argparse.ArgumentParser) -> None:
    """The sub-command's arguments."""
    parser.add_argument("--config", type=Path, default=None, help="SITL TOML (configs/sitl.toml)")
    parser.add_argument(
        "--link",
        default="udpout:127.0.0.1:14550",
        help="udpout:HOST:PORT, udpin:HOST:PORT (port 0: any), tcpin:HOST:PORT or pty",
    )
    parser.add_argument(
        "--speedup", type=float, default=1.0, help="simulated seconds per wall second (0: flat out)"
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of noise and gusts")
    parser.add_argument("--sysid", type=int, default=None, help="MAVLink system id (config)")
    parser.add_argument("--compid", type=int, default=None, help="MAVLink component id (config)")
    parser.add_argument(
        "--signing-key",
        type=Path,
        default=None,
        help="file with the signing key (64 hex digits, or a passphrase hashed with SHA-256)",
    )
    parser.add_argument(
        "--params-file",
        type=Path,
        default=None,
        help="load parameters from and save accepted changes to this 'NAME VALUE' file",
    )
    parser.add_argument(
        "--duration", type=float, default=None, help="stop after this many simulated seconds"
    )


def option_problem(args: argparse.Namespace) -> str | None:
    """Why the numeric options cannot run (one line naming the option and the rule), or None.

    argparse only checks that they parse: ``nan``, ``inf`` and negative numbers parse too, and
    ``--duration -1`` used to exit 0 at once, ``--duration nan`` to run for ever.
    """
    speedup, duration = args.speedup, args.duration
    if not (math.isfinite(speedup) and speedup >= 0):
        return f"--speedup: expected a finite number >= 0 (0: as fast as possible), got {speedup}"
    if duration is not None and not (math.isfinite(duration) and duration > 0):
        return f"--duration: expected a finite number of simulated seconds > 0, got {duration}"
    for name in ("sysid", "compid"):
        value = getattr(args, name)
        if value is not None and not 1 <= value <= 255:
            return f"--{name}: expected a MAVLink id 1..255, got {value}"
    return None


def run(args: argparse.Namespace) -> int:
    """Build the vehicle, open the link, serve until interrupted."""
    import dataclasses

    from coaxgcs.link.signing import load_key
    from coaxgcs.sitl.config import VehicleSettings, load_sitl
    from coaxgcs.sitl.links import Link, PtyLink, open_link
    from coaxgcs.sitl.server import SitlServer
    from coaxgcs.sitl.vehicle import Vehicle
    from controller.params import InvalidParameter

    problem = option_problem(args)
    if problem is not None:
        print(f"coaxgcs sitl: error: {problem}", file=sys.stderr)
        return 2  # a usage error
    setup = load_sitl(args.config)
    if args.sysid is not None or args.compid is not None:
        v = setup.sitl.vehicle
        try:
            ids = VehicleSettings(
                sysid=v.sysid if args.sysid is None else args.sysid,
                compid=v.compid if args.compid is None else args.compid,
            )
        except InvalidParameter as exc:
            raise ConfigError(None, f"--{exc.field}", exc.problem) from None
        setup = dataclasses.replace(setup, sitl=dataclasses.replace(setup.sitl, vehicle=ids))
    key = load_key(args.signing_key) if args.signing_key is not None else None
    vehicle = Vehicle(setup, seed=args.seed, params_file=args.params_file, signing=key is not None)
    link: Link = open_link(args.link)
    server = SitlServer(vehicle, link, speedup=args.speedup, signing_key=key)

    def _stop(_sig: int, _frame: FrameType | None) -> None:
        server.stop()

    signal.signal(signal.SIGTERM, _stop)
    # Started in the background by a script, the process inherits SIGINT ignored: it must still
    # stop on SIGINT as it does in a terminal (the console's simulator panel, a test's Ctrl-C).
    signal.signal(signal.SIGINT, signal.default_int_handler)
    if isinstance(link, PtyLink):
        print(f"SERIAL {link.device}", flush=True)
    # Everything built so far lives as long as the process: keep it out of the collector's
    # full passes, which otherwise walk numpy/scipy's objects in the middle of the loop.
    gc.collect()
    gc.freeze()
    print(f"SITL READY {link.description}", flush=True)
    try:
        server.run(duration_s=args.duration)
    finally:
        server.close()
        c = vehicle.counters
        print(
            f"SITL STOPPED t={vehicle.time_s:.3f}s rx={c.messages_received} "
            f"bad={c.bad_frames} unsigned={c.signing_rejected} failsafes={c.offboard_failsafes} "
            f"unknown={c.unknown_messages} wrong_target={c.wrong_target} "
            f"invalid={c.invalid_commands} faults={c.handler_faults} "
            f"params_refused={c.params_refused} lag_resets={server.lag_resets}",
            file=sys.stderr,
            flush=True,
        )
    return 0
