"""``coaxgcs sim SCENARIO.toml [--json] [--plot DIR]``: the paper's numerical studies.

Runs every controller of the scenario in closed loop (:func:`controller.sim.run_scenario`) and
prints, per controller and axis, the metrics of :mod:`controller.metrics`; ``--json`` prints one
JSON object instead (and nothing else on stdout); ``--plot DIR`` writes Figure 3-8 style PNGs.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from coaxgcs.sim_measure import metrics_json, simulate_and_measure

if TYPE_CHECKING:
    from controller.metrics import RunMetrics
    from controller.scenario import Scenario

__all__ = ["HELP", "configure", "format_table", "metrics_json", "run", "simulate_and_measure"]

HELP = "simulate a scenario (configs/scenarios/*.toml) and print the paper's metrics"


def configure(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``coaxgcs sim``."""
    parser.add_argument(
        "scenario",
        type=Path,
        help="scenario TOML file, e.g. configs/scenarios/paper-disturbance.toml",
    )
    parser.add_argument(
        "--json", action="store_true", help="print one JSON object instead of the table"
    )
    parser.add_argument(
        "--plot", type=Path, metavar="DIR", help="write Figure 3-8 style PNGs into DIR"
    )


def _fmt(v: float | None, spec: str, none: str = "never") -> str:
    if v is None:
        return none
    if not math.isfinite(v):
        return "diverged"
    return format(v, spec)


def format_table(scenario: Scenario, metrics: dict[str, RunMetrics]) -> str:
    """The human-readable table, one row per controller and axis."""
    head = (
        f"{'controller':<16} {'axis':<5} {'ts2% s':>7} {'ts5% s':>7} {'OS %':>7} "
        f"{'sse rad':>8} {'osc rad':>8} {'|u|max':>7} {'fail':>5} {'p50 µs':>7}"
    )
    lines = [
        f"scenario {scenario.name}: dt_s = {scenario.dt_s} s, duration {scenario.duration_s} s, "
        f"disturbance in {scenario.disturbance.units}",
        head,
        "-" * len(head),
    ]
    for name, m in metrics.items():
        for axis, a in m.axes.items():
            lines.append(
                f"{name:<16} {axis:<5} {_fmt(a.settling_2pct_s, '7.2f'):>7} "
                f"{_fmt(a.settling_5pct_s, '7.2f'):>7} {_fmt(a.overshoot_pct, '7.1f'):>7} "
                f"{_fmt(a.steady_state_error_rad, '8.4f'):>8} "
                f"{_fmt(a.oscillation_amplitude_rad, '8.4f'):>8} "
                f"{_fmt(a.peak_input_Nm, '7.2f'):>7} "
                f"{m.solver_failures:>5d} {m.step_time_us_p50:>7.0f}"
            )
    lines.append(
        "ts: settling (last exit from a 2 %/5 % band of the step); OS: overshoot; sse: mean |e| "
        "over the last 3 s; osc: amplitude at the disturbance frequency over the second half; "
        "fail: samples where the controller used its fallback."
    )
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Simulate, print the table (or JSON), write the figures if asked."""
    from coaxgcs.commands.pipes import native_stdout_to_stderr
    from coaxgcs.config import load_scenario

    scenario = load_scenario(args.scenario)
    with native_stdout_to_stderr() if args.json else contextlib.nullcontext():
        results, metrics = simulate_and_measure(scenario)  # OSQP's errors are printed on fd 1
    if args.plot is not None:
        from coaxgcs.sim_figures import write_figures

        paths = write_figures(scenario, results, args.plot)
        if not args.json:
            for p in paths:
                print(f"wrote {p}")
    if args.json:
        json.dump(metrics_json(scenario, metrics), sys.stdout, allow_nan=False)
        sys.stdout.write("\n")
    else:
        print(format_table(scenario, metrics))
    return 0
