"""Command-line options every command that talks to a vehicle shares, and opening the link.

``--connect URL``, ``--signing-key FILE``, ``--timeout S`` (how long to wait for the vehicle's
first heartbeat) and ``--link-timeout S`` (silence before the link counts as lost), both
checked by :data:`coaxgcs.commands.argtypes.seconds` (finite, > 0, at most a day).
"""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

from coaxgcs.commands.argtypes import seconds
from coaxgcs.errors import LinkError

if TYPE_CHECKING:
    from coaxgcs.link.runner import LinkRunner
    from coaxgcs.recorder.writer import Recorder


def add_link_arguments(parser: argparse.ArgumentParser, *, required: bool = True) -> None:
    """Add the shared link options to ``parser``."""
    parser.add_argument(
        "--connect",
        required=required,
        metavar="URL",
        help="udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT, tcpin:HOST:PORT or DEV[,BAUD]",
    )
    parser.add_argument("--signing-key", metavar="FILE", help="MAVLink 2 signing key file")
    parser.add_argument(
        "--timeout",
        type=seconds,
        default=10.0,
        metavar="S",
        help="seconds to wait for the vehicle's first heartbeat (default 10)",
    )
    parser.add_argument(
        "--link-timeout",
        type=seconds,
        default=3.0,
        metavar="S",
        help="heartbeat silence after which the link is lost (default 3)",
    )


def parse_rates(items: list[str] | None) -> dict[str, float] | None:
    """``["ATTITUDE=100", ...]`` into a rate table (None: the defaults)."""
    if not items:
        return None
    rates: dict[str, float] = {}
    for item in items:
        name, sep, hz = item.partition("=")
        try:
            rates[name.strip().upper()] = float(hz)
        except ValueError:
            raise LinkError(f"--rate {item!r}: expected MESSAGE=HZ, e.g. ATTITUDE=100") from None
        if not sep:
            raise LinkError(f"--rate {item!r}: expected MESSAGE=HZ, e.g. ATTITUDE=100")
    return rates


def open_link(
    args: argparse.Namespace,
    *,
    recorder: Recorder | None = None,
    intervals_hz: dict[str, float] | None = None,
) -> LinkRunner:
    """Start a :class:`LinkRunner` from the shared options and wait for the vehicle.

    Raises :class:`LinkError` (or :class:`ConfigError` for a bad key file) with one line saying
    why; the runner is closed again on failure.
    """
    from coaxgcs.link.protocol import DEFAULT_INTERVALS_HZ, LinkConfig
    from coaxgcs.link.runner import LinkRunner
    from coaxgcs.link.signing import load_key
    from coaxgcs.recorder.tap import record_link
    from controller.params import InvalidParameter

    key = load_key(args.signing_key) if getattr(args, "signing_key", None) else None
    try:
        config = LinkConfig(
            link_timeout_s=args.link_timeout,
            intervals_hz=dict(DEFAULT_INTERVALS_HZ if intervals_hz is None else intervals_hz),
        )
    except InvalidParameter as exc:
        raise LinkError(f"{exc.field}: {exc.problem}") from None
    runner = LinkRunner(args.connect, link_config=config, signing_key=key)
    if recorder is not None:
        record_link(runner, recorder)
    runner.start()
    try:
        runner.wait_for_vehicle(args.timeout)
    except BaseException:
        runner.close()
        raise
    return runner
