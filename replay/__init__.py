"""Flight logs into numpy columns, per-step metrics, the paper's Figure 9, rerun recordings.

The public API::

    from replay import load, find_steps, step_metrics, analyze
    log = load("flight.mcap")                  # or .tlog, .bin, .ulg
    steps = find_steps(log, "roll")
    metrics = [step_metrics(log, s) for s in steps]
    from replay.figures import write_figure9   # matplotlib
    from replay.rerun_view import write_rrd    # rerun-sdk
"""

from replay.flightlog import FlightLog, Gap, StepMarker, Stream
from replay.log import load
from replay.metrics import StepMetrics, analyze, step_metrics, summarize
from replay.steps import Step, find_steps

__all__ = [
    "FlightLog",
    "Gap",
    "Step",
    "StepMarker",
    "StepMetrics",
    "Stream",
    "analyze",
    "find_steps",
    "load",
    "step_metrics",
    "summarize",
]
