"""``coaxgcs log``: what a log holds (``info``) and rewriting a damaged MCAP one (``repair``)."""

from __future__ import annotations

import argparse
import json
import sys
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

HELP = "flight logs: info (topics, counts, rates, metadata, damage) and repair (MCAP)"


def configure(parser: argparse.ArgumentParser) -> None:
    """Sub-commands of ``log``."""
    sub = parser.add_subparsers(dest="log_command", metavar="ACTION", required=True)
    info = sub.add_parser(
        "info", help="format, topics, message counts, rates, duration, metadata and damage"
    )
    info.add_argument("file", metavar="FILE")
    info.add_argument("--json", action="store_true", help="print JSON instead of a table")
    info.add_argument(
        "--params", action="store_true", help="also list the parameter snapshot in full"
    )
    repair = sub.add_parser(
        "repair",
        help="rewrite a truncated or damaged MCAP log as a valid one (the input is never changed "
        "unless --in-place, which keeps FILE.bak)",
    )
    repair.add_argument("file", metavar="FILE")
    repair.add_argument(
        "--out", metavar="OUT", help="where to write (default: NAME.repaired.mcap beside FILE)"
    )
    repair.add_argument(
        "--in-place",
        action="store_true",
        help="replace FILE itself, keeping the original as FILE.bak",
    )


def run(args: argparse.Namespace) -> int:
    """Dispatch to ``info`` or ``repair``."""
    if args.log_command == "repair":
        return _repair(args)
    return _info(args)


def _repair(args: argparse.Namespace) -> int:
    from coaxgcs.recorder.repair import repair, same_file

    if args.out is not None and not args.in_place and same_file(Path(args.file), Path(args.out)):
        print(
            f"coaxgcs log repair: error: --out {args.out} is the input; repair never writes over "
            "its input unless --in-place is given (which keeps FILE.bak)",
            file=sys.stderr,
        )
        return 2
    if args.out is not None and args.in_place and not same_file(Path(args.file), Path(args.out)):
        print(
            "coaxgcs log repair: error: --in-place and --out OTHER exclude each other",
            file=sys.stderr,
        )
        return 2
    report = repair(args.file, None if args.in_place else args.out, in_place=args.in_place)
    for bad in report.bad_chunks:
        print(f"dropped {bad.describe()}", file=sys.stderr)
    for dmg in report.damage:
        print(f"skipped {dmg.describe()}", file=sys.stderr)
    state = "was complete" if report.was_complete else f"was truncated ({report.problem})"
    if report.bad_chunks or report.damage:
        state += f" and damaged: {len(report.bad_chunks)} corrupt chunks dropped"
        state += f", {report.lost_messages} messages lost"
    backup = f"; the original is kept as {report.backup}" if report.backup else ""
    print(
        f"{report.output}: {report.messages} messages on {report.channels} channels, "
        f"{report.metadata} metadata records recovered; the original {state}{backup}"
    )
    return 0


def _time(ns: int | None) -> str:
    if ns is None:
        return "-"
    return datetime.fromtimestamp(ns / 1e9, tz=UTC).isoformat(timespec="milliseconds")


def _state(s: Any) -> str:
    """One line: complete, truncated (and whether repair helps), damaged."""
    if s.records == 0:
        return "holds no MCAP records after its magic bytes: nothing to read or repair"
    parts = []
    if s.complete:
        parts.append("complete")
    else:
        parts.append(f"TRUNCATED ({s.problem}); `coaxgcs log repair` rewrites what is readable")
    if s.bad_chunks or s.damage or s.crc_problem:
        lost = sum(b.messages for b in s.bad_chunks)
        parts.append(
            f"DAMAGED: {len(s.bad_chunks)} corrupt chunks ({lost} messages), "
            f"{len(s.damage)} unreadable byte ranges"
            + (f", {s.crc_problem}" if s.crc_problem and not s.bad_chunks else "")
        )
    return "; ".join(parts)


def _foreign_info(args: argparse.Namespace) -> int:
    from coaxgcs.errors import LogError
    from replay.errors import ReplayError
    from replay.foreign_info import describe

    try:
        s = describe(args.file)
    except ReplayError as exc:
        raise LogError(str(exc)) from None
    for w in s.warnings:
        print(f"warning: {w}", file=sys.stderr)
    if args.json:
        doc = {
            "file": str(s.path),
            "format": s.format,
            "duration_s": s.duration_s,
            "messages": s.message_count,
            "types": {
                m.name: {"count": m.count, "rate_hz": m.rate_hz} for m in s.messages.values()
            },
            "parameters": len(s.parameters),
        }
        if args.params:
            doc["parameter_values"] = s.parameters
        print(json.dumps(doc, indent=2))
        return 0
    print(f"{s.path}: {s.format}")
    print(
        f"  {s.duration_s:.2f} s of log time, {s.message_count} messages of {len(s.messages)} types"
    )
    width = max((len(n) for n in s.messages), default=10)
    print(f"  {'message':<{width}}  {'count':>8}  {'rate':>9}")
    for m in sorted(s.messages.values(), key=lambda m: m.name):
        print(f"  {m.name:<{width}}  {m.count:>8}  {m.rate_hz:7.1f}Hz")
    if not args.params:
        print(f"  parameters: {len(s.parameters)} (--params lists them)")
    else:
        print(f"  parameters: {len(s.parameters)}")
        for name, value in sorted(s.parameters.items()):
            print(f"    {name} = {value:g}")
    return 0


def _info(args: argparse.Namespace) -> int:
    from coaxgcs.recorder.repair import summarize
    from replay.foreign_info import FORMATS
    from replay.schema import META_PARAMS

    if Path(args.file).suffix.lower() in FORMATS:
        return _foreign_info(args)
    s = summarize(args.file)
    if args.json:
        print(
            json.dumps(
                {
                    "file": str(s.path),
                    "format": "mcap",
                    "complete": s.complete,
                    "problem": s.problem,
                    "corrupt_chunks": [
                        {"offset": b.offset, "problem": b.problem, "topics": b.counts}
                        for b in s.bad_chunks
                    ],
                    "damage": [
                        {"offset": d.offset, "end": d.end, "problem": d.problem} for d in s.damage
                    ],
                    "crc_problem": s.crc_problem,
                    "start_unix_ns": s.start_ns,
                    "end_unix_ns": s.end_ns,
                    "duration_s": s.duration_s,
                    "messages": s.message_count,
                    "topics": {
                        t.topic: {"schema": t.schema_name, "count": t.count, "rate_hz": t.rate_hz}
                        for t in s.topics.values()
                    },
                    "metadata": s.metadata,
                },
                indent=2,
            )
        )
        return 0
    print(f"{s.path}: {_state(s)}")
    for bad in s.bad_chunks:
        print(f"  {bad.describe()}")
    for dmg in s.damage:
        print(f"  {dmg.describe()}")
    print(f"  {_time(s.start_ns)} .. {_time(s.end_ns)}  ({s.duration_s:.2f} s)")
    print(f"  {s.message_count} messages on {len(s.topics)} topics")
    width = max((len(t) for t in s.topics), default=10)
    print(f"  {'topic':<{width}}  {'count':>8}  {'rate':>9}  schema")
    for t in sorted(s.topics.values(), key=lambda t: t.topic):
        print(f"  {t.topic:<{width}}  {t.count:>8}  {t.rate_hz:7.1f}Hz  {t.schema_name}")
    for name, data in s.metadata.items():
        if name == META_PARAMS and not args.params:
            print(f"  metadata {name}: {len(data)} parameters (--params lists them)")
            continue
        print(f"  metadata {name}:")
        for key, value in data.items():
            print(f"    {key} = {value}")
    return 0
