"""``coaxgcs log``: what an MCAP log holds (``info``) and rewriting a truncated one (``repair``)."""

from __future__ import annotations

import argparse
import json
import sys
from datetime import UTC, datetime

HELP = "MCAP logs: info (topics, counts, rates, metadata) and repair (truncated files)"


def configure(parser: argparse.ArgumentParser) -> None:
    """Sub-commands of ``log``."""
    sub = parser.add_subparsers(dest="log_command", metavar="ACTION", required=True)
    info = sub.add_parser("info", help="topics, message counts, rates, duration and metadata")
    info.add_argument("file", metavar="FILE")
    info.add_argument("--json", action="store_true", help="print JSON instead of a table")
    info.add_argument(
        "--params", action="store_true", help="also list the parameter snapshot in full"
    )
    repair = sub.add_parser("repair", help="rewrite a truncated log (e.g. after kill -9) as valid")
    repair.add_argument("file", metavar="FILE")
    repair.add_argument(
        "--out", metavar="OUT", help="write here instead of in place (in place keeps FILE.bak)"
    )


def run(args: argparse.Namespace) -> int:
    """Dispatch to ``info`` or ``repair``."""
    if args.log_command == "repair":
        return _repair(args)
    return _info(args)


def _repair(args: argparse.Namespace) -> int:
    from coaxgcs.recorder.repair import repair

    report = repair(args.file, args.out)
    state = "was complete" if report.was_complete else f"was truncated ({report.problem})"
    print(
        f"{report.output}: {report.messages} messages on {report.channels} channels, "
        f"{report.metadata} metadata records recovered; the original {state}"
    )
    return 0


def _time(ns: int | None) -> str:
    if ns is None:
        return "-"
    return datetime.fromtimestamp(ns / 1e9, tz=UTC).isoformat(timespec="milliseconds")


def _info(args: argparse.Namespace) -> int:
    from coaxgcs.recorder.repair import summarize
    from replay.schema import META_PARAMS

    s = summarize(args.file)
    if args.json:
        print(
            json.dumps(
                {
                    "file": str(s.path),
                    "complete": s.complete,
                    "problem": s.problem,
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
    state = "complete" if s.complete else f"TRUNCATED ({s.problem}); `coaxgcs log repair` fixes it"
    print(f"{s.path}: {state}")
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
    sys.stdout.flush()
    return 0
