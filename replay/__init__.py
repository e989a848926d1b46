"""Flight logs into numpy columns, per-step metrics, the paper's Figure 9, rerun recordings.

The public API::

    from replay import load, find_steps, step_metrics, analyze
    log = load("flight.mcap")                  # or .tlog, .bin, .ulg
    steps = find_steps(log, "roll")
    metrics = [step_metrics(log, s) for s in steps]
    from replay.figures import write_figure9   # matplotlib
    from replay.rerun_view import write_rrd    # rerun-sdk
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from replay.flightlog import FlightLog, Gap, StepMarker, Stream
from replay.log import load
from replay.steps import Step, find_steps

if TYPE_CHECKING:
    from replay.metrics import StepMetrics, analyze, step_metrics, summarize

_METRICS = ("StepMetrics", "analyze", "step_metrics", "summarize")


def __getattr__(name: str) -> Any:
    """The metrics on first use: they import :mod:`controller` (and scipy.signal with it),
    seconds of start-up that loading a log alone does not need."""
    if name in _METRICS:
        from replay import metrics

        return getattr(metrics, name)
    raise AttributeError(f"module 'replay' has no attribute {name!r}")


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
