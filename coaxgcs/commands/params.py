"""``coaxgcs params``: pull, push and diff ``.parm`` files, and upload the controller's gains."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from coaxgcs.wording import plural

HELP = "vehicle parameters: pull, push, diff (.parm files) and upload-gains"


def configure(parser: argparse.ArgumentParser) -> None:
    """Sub-commands of ``params``, each with the link options."""
    from coaxgcs.commands.link_options import add_link_arguments

    sub = parser.add_subparsers(dest="params_command", metavar="ACTION", required=True)
    pull = sub.add_parser("pull", help="download every parameter into a .parm file")
    pull.add_argument("--out", required=True, metavar="FILE.parm")
    push = sub.add_parser("push", help="set the values of a .parm file, each verified")
    push.add_argument("file", metavar="FILE.parm")
    diff = sub.add_parser("diff", help="compare the vehicle's parameters with a .parm file")
    diff.add_argument("file", metavar="FILE.parm")
    gains = sub.add_parser(
        "upload-gains", help="compute, upload and verify the controller's gains, then switch"
    )
    gains.add_argument(
        "--controller", metavar="FILE", help="controller TOML (default configs/controller.toml)"
    )
    gains.add_argument(
        "--airframe", metavar="FILE", help="airframe TOML (default configs/airframe.toml)"
    )
    for p in (push, diff):
        p.add_argument(
            "--autopilot",
            choices=("coaxgcs", "ardupilot", "px4"),
            help="whose read-only and volatile parameters push skips (default: the heartbeat's)",
        )
    for p in (pull, push, diff, gains):
        add_link_arguments(p)
        p.add_argument("--quiet", action="store_true", help="no progress output")


def run(args: argparse.Namespace) -> int:
    """Open the link (no telemetry streams asked for), then do the action."""
    from coaxgcs.commands.link_options import open_link

    action = args.params_command
    if action in ("push", "diff"):
        from coaxgcs.params import parmfile

        file_values = parmfile.load(args.file)  # a bad file is refused before connecting
    if action == "upload-gains":
        from coaxgcs.config import load_airframe, load_controller

        controller = load_controller(args.controller) if args.controller else load_controller()
        airframe = load_airframe(args.airframe) if args.airframe else load_airframe()
    runner = open_link(args, intervals_hz={})
    try:
        if action == "pull":
            return _pull(runner, args)
        if action == "push":
            return _push(runner, args, file_values)
        if action == "diff":
            return _diff(runner, args, file_values)
        return _upload(runner, args, controller, airframe)
    finally:
        runner.close()


def _progress(args: argparse.Namespace) -> Any:
    if args.quiet:
        return None
    tty = sys.stderr.isatty()

    def show(received: int, total: int) -> None:
        if tty:
            print(f"\rparameters {received}/{total or '?'}", end="", file=sys.stderr, flush=True)
        elif total and received == total:
            print(f"parameters {received}/{total}", file=sys.stderr)

    return show


def _download(runner: Any, args: argparse.Namespace) -> dict[str, float]:
    from coaxgcs.errors import ParameterError

    done = runner.pull_params(progress=_progress(args))
    if not args.quiet and sys.stderr.isatty():
        print(file=sys.stderr)
    if not done.complete:
        shown = ", ".join(str(i) for i in done.missing[:8])
        if done.total == 0:
            raise ParameterError(f"the vehicle sent no parameters{runner.signing_hint()}")
        raise ParameterError(
            f"download incomplete: {done.total - len(done.missing)} of {done.total} parameters "
            f"(missing indices {shown}{' ...' if len(done.missing) > 8 else ''})"
        )
    return {name: v.value for name, v in done.values.items()}


def _pull(runner: Any, args: argparse.Namespace) -> int:
    from coaxgcs.params import parmfile

    values = _download(runner, args)
    v = runner.vehicle
    parmfile.save(
        args.out,
        values,
        header=f"coaxgcs params pull {args.connect}: vehicle {v.system_id}/{v.component_id}, "
        f"{plural(len(values), 'parameter')}",
    )
    print(f"{args.out}: {plural(len(values), 'parameter')}", file=sys.stderr)
    return 0


def _diff(runner: Any, args: argparse.Namespace, file_values: dict[str, float]) -> int:
    from coaxgcs.contract.profiles import select_profile
    from coaxgcs.params import parmfile

    d = parmfile.diff(_download(runner, args), file_values)
    profile = select_profile(runner.vehicle.autopilot, getattr(args, "autopilot", None))
    names = [*d.changed, *d.added, *d.removed]
    notes = {n: "push skips it: read-only or volatile" for n in names if profile.excluded(n)}
    for line in d.lines(new_label=Path(args.file).name, notes=notes):
        print(line)
    if d.empty:
        print("no differences", file=sys.stderr)
        return 0
    return 1  # as diff(1) does: the file and the vehicle differ


def _push(runner: Any, args: argparse.Namespace, file_values: dict[str, float]) -> int:
    from coaxgcs.contract.profiles import select_profile
    from coaxgcs.errors import ParameterError
    from coaxgcs.params import parmfile

    vehicle = _download(runner, args)
    profile = select_profile(runner.vehicle.autopilot, getattr(args, "autopilot", None))
    # Read-only and volatile parameters the autopilot keeps itself (ground pressure, run time,
    # mission count): writing a pulled value back is refused or resets the vehicle's own count.
    kept, skipped = profile.split_exclusions(file_values)
    d = parmfile.diff(vehicle, {name: file_values[name] for name in kept})
    unknown = sorted(d.added)  # in the file, not on the vehicle: nothing to set
    todo = {name: new for name, (_, new) in d.changed.items()}
    results = runner.set_params(todo) if todo else {}
    failed = [r for r in results.values() if not r.ok]
    for name in skipped:
        print(f"skip {name}: read-only or volatile on {profile.autopilot}, never written back")
    for r in sorted(results.values(), key=lambda r: r.name):
        print(("ok   " if r.ok else "FAIL ") + r.describe())
    for name in unknown:
        print(f"FAIL {name}: not a parameter of the vehicle")
    equal = len(kept) - len(todo) - len(unknown)
    n_failed = len(failed) + len(unknown)
    print(
        f"{len(results) - len(failed)} set and verified, {equal} already equal, "
        f"{len(skipped)} skipped, {n_failed} failed",
        file=sys.stderr,
    )
    problems = [r.describe() for r in failed] + [
        f"{n}: not a parameter of the vehicle" for n in unknown
    ]
    if problems:
        shown = "; ".join(problems[:4]) + (
            f" (+{len(problems) - 4} more)" if len(problems) > 4 else ""
        )
        raise ParameterError(f"{plural(len(problems), 'parameter')} not set: {shown}")
    return 0


def _upload(runner: Any, args: argparse.Namespace, controller: Any, airframe: Any) -> int:
    from coaxgcs.errors import ParameterError
    from coaxgcs.params.gains import upload_gains

    report = upload_gains(runner, controller, airframe)
    if not args.quiet:
        for r in report.failed:
            print("FAIL " + r.describe(), file=sys.stderr)
        for text in report.vehicle_messages:
            print(f"vehicle: {text}", file=sys.stderr)
    if not report.ok:
        raise ParameterError(report.summary())
    print(report.summary())
    return 0
