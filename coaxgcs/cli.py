"""The ``coaxgcs`` command line: a table of sub-commands, each in :mod:`coaxgcs.commands`.

Expected failures (:class:`coaxgcs.errors.CoaxgcsError`) end as one line on stderr and exit
code 1; an interrupt exits 130; a closed standard output (``| head``) ends quietly with 141, as
for a Unix tool killed by SIGPIPE. Anything else is a bug and keeps its traceback.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import sys
from collections.abc import Mapping, Sequence
from types import ModuleType

from coaxgcs import __version__
from coaxgcs.commands.pipes import quiet_on_broken_pipe
from coaxgcs.errors import CoaxgcsError

#: Sub-command name -> module implementing it, in the order ``--help`` lists them.
COMMANDS: dict[str, str] = {
    "tui": "coaxgcs.commands.tui",
    "demo": "coaxgcs.commands.demo",
    "fly": "coaxgcs.commands.fly",
    "card": "coaxgcs.commands.card",
    "sitl": "coaxgcs.commands.sitl",
    "record": "coaxgcs.commands.record",
    "params": "coaxgcs.commands.params",
    "log": "coaxgcs.commands.log",
    "replay": "coaxgcs.commands.replay",
    "sim": "coaxgcs.commands.sim",
    "campaign": "coaxgcs.commands.campaign",
    "sysid": "coaxgcs.commands.sysid",
    "init": "coaxgcs.commands.init",
}

#: What ``coaxgcs`` with no sub-command runs (the TUI once it exists).
DEFAULT_COMMAND = "tui"


def _available() -> dict[str, ModuleType]:
    mods: dict[str, ModuleType] = {}
    for name, path in COMMANDS.items():
        if importlib.util.find_spec(path) is not None:
            mods[name] = importlib.import_module(path)
    return mods


def build_parser() -> tuple[argparse.ArgumentParser, dict[str, ModuleType]]:
    """The argument parser with every sub-command that is installed."""
    parser = argparse.ArgumentParser(
        prog="coaxgcs",
        description="Ground station and flight-test tool for coaxial-helicopter attitude control.",
    )
    parser.add_argument("--version", action="version", version=f"coaxgcs {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    mods = _available()
    for name, mod in mods.items():
        p = sub.add_parser(name, help=mod.HELP, description=mod.HELP)
        mod.configure(p)
    return parser, mods


#: Options of ``coaxgcs`` itself; any other leading option belongs to the default command.
TOP_LEVEL_OPTIONS = frozenset({"-h", "--help", "--version"})


def default_command_argv(argv: list[str], mods: Mapping[str, ModuleType]) -> list[str]:
    """``coaxgcs [OPTIONS]`` is ``coaxgcs tui [OPTIONS]``: nothing, or an option that is not
    ``coaxgcs``'s own, first, runs the default command with the same arguments."""
    if DEFAULT_COMMAND not in mods:
        return argv
    first = argv[0].split("=", 1)[0] if argv else ""
    if not argv or (first.startswith("-") and first not in TOP_LEVEL_OPTIONS):
        return [DEFAULT_COMMAND, *argv]
    return argv


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``coaxgcs`` console script."""
    parser, mods = build_parser()
    args_list = default_command_argv(list(sys.argv[1:] if argv is None else argv), mods)
    args = parser.parse_args(args_list)
    if args.command is None:
        parser.print_help()
        return 2
    command = mods[args.command]
    try:
        return quiet_on_broken_pipe(lambda: int(command.run(args)))
    except CoaxgcsError as exc:
        print(f"coaxgcs {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"coaxgcs {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
