"""``coaxgcs campaign FILE.toml --out DIR [--workers N] [--scheduler tcp://HOST:PORT]
[--backend serial|dask] [--resume] [--json] [--only RUN_ID]``: robustness campaigns.

Runs every run of a campaign file (``configs/campaigns/*.toml``, :mod:`coaxgcs.campaign.spec`)
serially or on Dask, streams the rows into ``DIR/runs.parquet``, writes ``DIR/summary.json`` and
the plots. ``--only RUN_ID`` runs one run here and prints its rows (and, with ``--out``, writes
its scenario files), which is how a single run is reproduced.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import signal
import sys
from pathlib import Path
from typing import Any

from coaxgcs.commands import argtypes

HELP = "run a robustness campaign (configs/campaigns/*.toml) serially or on a Dask cluster"


_positive_int = argtypes.whole_number(1, "a positive integer")
_run_id = argtypes.whole_number(0, "a run id (an integer >= 0)")


def configure(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``coaxgcs campaign``."""
    #: 16 runs per task: about 2.4 s of CPU against some ms of scheduling (benchmarks/campaign.py)
    default_chunk = 16
    parser.add_argument("campaign", type=Path, help="campaign TOML file (configs/campaigns/)")
    parser.add_argument("--out", type=Path, metavar="DIR", help="results directory")
    parser.add_argument(
        "--backend",
        choices=("serial", "dask"),
        default="dask",
        help="serial: in this process; dask (default): a LocalCluster or --scheduler",
    )
    parser.add_argument(
        "--workers", type=_positive_int, metavar="N", help="LocalCluster processes (CPU count)"
    )
    parser.add_argument(
        "--scheduler", metavar="tcp://HOST:PORT", help="use a running Dask scheduler"
    )
    parser.add_argument("--resume", action="store_true", help="skip the runs already in DIR")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON on stdout")
    parser.add_argument("--only", type=_run_id, metavar="RUN_ID", help="run this one run here")
    parser.add_argument("--no-plots", action="store_true", help="skip the figures")
    parser.add_argument(
        "--batch-runs",
        type=_positive_int,
        default=25,
        metavar="N",
        help="runs per parquet part written while running (default 25)",
    )
    parser.add_argument(
        "--chunk",
        type=_positive_int,
        default=default_chunk,
        metavar="N",
        help=f"runs per Dask task (default {default_chunk})",
    )


def run(args: argparse.Namespace) -> int:
    """Validate everything, then run the campaign (or the one run of ``--only``)."""
    from coaxgcs.campaign.spec import load_campaign

    if args.backend == "serial" and (args.workers is not None or args.scheduler is not None):
        print("coaxgcs campaign: error: --workers/--scheduler need --backend dask", file=sys.stderr)
        return 2
    if args.workers is not None and args.scheduler is not None:
        print("coaxgcs campaign: error: give --workers or --scheduler, not both", file=sys.stderr)
        return 2
    if args.scheduler is not None and not args.scheduler.startswith(("tcp://", "tls://")):
        print(
            "coaxgcs campaign: error: --scheduler: expected tcp://HOST:PORT, "
            f"got {args.scheduler!r}",
            file=sys.stderr,
        )
        return 2
    campaign = load_campaign(args.campaign)
    if args.only is not None:
        return _run_only(campaign, args)
    if args.out is None:
        print("coaxgcs campaign: error: --out DIR is required", file=sys.stderr)
        return 2
    from coaxgcs.campaign.execute import Options, run_campaign

    # SIGTERM (and a background job's ignored SIGINT) end the campaign like Ctrl-C: the batch in
    # hand is written, so --resume keeps every finished run.
    signal.signal(signal.SIGTERM, _interrupt)
    options = Options(
        backend=args.backend,
        workers=args.workers,
        scheduler=args.scheduler,
        resume=args.resume,
        plots=not args.no_plots,
        batch_runs=args.batch_runs,
        chunk_runs=args.chunk,
    )
    from coaxgcs.commands.pipes import native_stdout_to_stderr

    # With --json the summary must be alone on stdout: OSQP's C library prints its errors there
    # (a 1,000-run campaign printed dozens ahead of the JSON, which then did not parse).
    with native_stdout_to_stderr() if args.json else contextlib.nullcontext():
        summary = run_campaign(campaign, args.out, options)
    if args.json:
        json.dump(summary, sys.stdout, allow_nan=False)
        sys.stdout.write("\n")
    else:
        print(format_summary(summary))
        print(f"results in {args.out}/runs.parquet, summary.json and *.png")
    return 0


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def format_summary(summary: dict[str, Any]) -> str:
    """Pass rates and the median settling and error per controller, as a table."""
    lines = [
        f"campaign {summary['campaign']}: {summary['runs']} runs, seed {summary['seed']}",
        f"{'controller':<30} {'pass':>6} {'rate':>6}  failures by cause",
    ]
    for name, c in summary["controllers"].items():
        rate = "-" if c["pass_rate"] is None else f"{100 * c['pass_rate']:.1f}%"
        causes = ", ".join(f"{k} {v}" for k, v in c["failures_by_cause"].items()) or "none"
        lines.append(f"{name:<30} {c['passed']:>6} {rate:>6}  {causes}")
    return "\n".join(lines)


def _run_only(campaign: Any, args: argparse.Namespace) -> int:
    from coaxgcs.campaign.runs import run_rows
    from coaxgcs.campaign.scenario_file import write_scenario
    from controller.campaign import run_spec, scenario_for

    if args.only >= campaign.n_runs:
        print(
            f"coaxgcs campaign: error: --only {args.only}: the campaign has runs "
            f"0..{campaign.n_runs - 1}",
            file=sys.stderr,
        )
        return 2
    from coaxgcs.commands.pipes import native_stdout_to_stderr

    spec = run_spec(campaign, args.only)
    with native_stdout_to_stderr() if args.json else contextlib.nullcontext():
        rows = run_rows(campaign, spec)
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        for controller in campaign.controllers:
            path = args.out / f"run-{spec.index}-{controller.replace('/', '-')}.toml"
            write_scenario(scenario_for(campaign, spec, controller), path)
            print(f"wrote {path}", file=sys.stderr)
    clean = [{k: _json_value(v) for k, v in r.items()} for r in rows]
    if args.json:
        json.dump(
            {"run_id": spec.index, "seed": spec.seed, "rows": clean}, sys.stdout, allow_nan=False
        )
        sys.stdout.write("\n")
    else:
        print(f"run {spec.index} (seed {spec.seed}): {spec.values}")
        for r in rows:
            verdict = "pass" if r["passed"] else f"FAIL {r['fail_causes']}"
            print(
                f"  {r['controller']:<28} {r['axis']:<5} ts5% {r['settling_5pct_s']} "
                f"sse {r['steady_state_error_rad']} {r['status']} {verdict}"
                + (f" ({r['error']})" if r["error"] else "")
            )
    return 0


def _json_value(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v
