"""The flights in a log folder (this session's and earlier ones), read with replay's own code.

A flight is one card's MCAP log (``<card>-<time>.mcap``, written by the console or ``fly``);
the console's between-card logs (``console-<time>.mcap``) are not flights. Each is read once
with :func:`replay.mcap_reader.read_mcap` and :func:`replay.mcap_log.flightlog_from_content`
(what :func:`replay.mcap_log.load_mcap` does, keeping the events to find how the card ended),
its steps measured with :func:`replay.metrics.analyze` and its Figure 9 panels taken from
:func:`coaxgcs.console.figure9_view.figure9_panels`. Two flights are compared with
:func:`replay.compare.compare`, as ``coaxgcs replay --compare`` does.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from coaxgcs.console.figure9_view import figure9_panels, metric_rows, thin_rows
from coaxgcs.console.state import Figure9Panels, StepRow
from coaxgcs.console.telemetry import FloatArray

if TYPE_CHECKING:
    from replay.compare import Run
    from replay.flightlog import FlightLog
    from replay.metrics import StepMetrics

#: The console's between-card logs (not flights).
CONSOLE_LOG_PREFIX = "console-"


@dataclass(frozen=True)
class FlightFile:
    """One flight log found in the folder (not read yet)."""

    path: Path
    size_bytes: int
    mtime_s: float


@dataclass(frozen=True)
class Flight:
    """One flight as the flights screen lists and opens it."""

    path: Path
    card: str  # the card's name from the log's metadata (else the file's stem)
    started_unix_s: float  # when the recording started (the file's time when not recorded)
    outcome: str  # "completed", "aborted", "preflight_failed", ... ("unreadable: ...")
    reason: str
    steps: tuple[StepRow, ...] = ()
    panels: Figure9Panels | None = None
    metrics: tuple[StepMetrics, ...] = ()
    log: FlightLog | None = None

    @property
    def readable(self) -> bool:
        """replay could read it."""
        return self.log is not None

    @property
    def date(self) -> str:
        """UTC ``YYYY-MM-DD HH:MM`` of the start."""
        return time.strftime("%Y-%m-%d %H:%M", time.gmtime(self.started_unix_s))


def flight_files(log_dir: Path) -> list[FlightFile]:
    """The card logs in ``log_dir``, newest first (none when the folder does not exist)."""
    if not log_dir.is_dir():
        return []
    out = []
    for p in log_dir.glob("*.mcap"):
        if p.name.startswith(CONSOLE_LOG_PREFIX) or not p.is_file():
            continue
        st = p.stat()
        out.append(FlightFile(p, st.st_size, st.st_mtime))
    return sorted(out, key=lambda f: (f.mtime_s, f.path.name), reverse=True)


def _outcome(events: Sequence[Mapping[str, Any]], log: FlightLog) -> tuple[str, str]:
    """How the card ended, from its ``session_end`` event (the session's own verdict)."""
    for rec in reversed(events):
        if rec.get("kind") == "session_end":
            text = str(rec.get("text", ""))
            outcome = str(rec.get("outcome") or text.split(":", 1)[0] or "ended")
            return outcome, text.split(": ", 1)[1] if ": " in text else ""
    if log.aborts:
        return "aborted", log.aborts[-1][1]
    return "unfinished", "the log has no end of session (cut short?)"


def read_flight(f: FlightFile | Path, axis: str = "roll") -> Flight:
    """Read one flight log with replay (a log replay cannot read is a Flight saying why)."""
    from replay import schema
    from replay.errors import LogReadError
    from replay.mcap_log import SKIPPED_TOPICS, flightlog_from_content
    from replay.mcap_reader import read_mcap
    from replay.metrics import analyze

    path = f.path if isinstance(f, FlightFile) else Path(f)
    mtime = f.mtime_s if isinstance(f, FlightFile) else path.stat().st_mtime
    try:
        content = read_mcap(path, skip_topics=SKIPPED_TOPICS, text_topics=[schema.EVENTS.topic])
        log = flightlog_from_content(content, path)
    except (LogReadError, OSError, ValueError) as exc:
        return Flight(path, path.stem, mtime, "unreadable", str(exc))
    card = log.metadata.get(schema.META_CARD, {}).get("name") or path.stem
    started = log.metadata.get(schema.META_RECORDING, {}).get("started_unix_ns", "")
    try:
        started_s = int(started) / 1e9
    except ValueError:
        started_s = mtime
    events = content.topics.get(schema.EVENTS.topic)
    outcome, reason = _outcome(events.records if events is not None else [], log)
    metrics = analyze(log, axis)
    return Flight(
        path,
        card,
        started_s,
        outcome,
        reason,
        steps=metric_rows(metrics),
        panels=figure9_panels(log, axis),
        metrics=tuple(metrics),
        log=log,
    )


@dataclass(frozen=True)
class FlightComparison:
    """Two flights: their normalized step responses, metric summaries, differing parameters."""

    labels: tuple[str, str]
    #: Per flight, its steps aligned at their start, normalized (1 = reference): rows (t, y).
    aligned: tuple[tuple[FloatArray, ...], tuple[FloatArray, ...]]
    #: Metric name -> (mean of flight A, mean of flight B); None where a flight has none.
    means: dict[str, tuple[float | None, float | None]]
    step_counts: tuple[int, int]
    #: "record.key" -> (value in A, value in B); None: absent from that log.
    differences: dict[str, tuple[str | None, str | None]]
    table: str  # replay's own comparison table, as ``replay --compare`` prints it


def compare_flights(a: Flight, b: Flight, axis: str = "roll") -> FlightComparison:
    """Compare two readable flights with :func:`replay.compare.compare` (their analyses
    reused)."""
    from replay.compare import aligned_steps, compare, table

    if a.log is None or b.log is None:
        bad = a if a.log is None else b
        raise ValueError(f"{bad.path}: cannot compare an unreadable log ({bad.reason})")
    c = compare([a.log, b.log], axis, metrics=[list(a.metrics), list(b.metrics)])
    ra, rb = c.runs

    def aligned(run: Run) -> tuple[FloatArray, ...]:
        return tuple(thin_rows(np.column_stack([t, y])) for t, y in aligned_steps(run))

    means = {
        name: (ra.summary[name].mean, rb.summary[name].mean)
        for name in ra.summary
        if name in rb.summary
    }
    diffs = {k: (v[0], v[1]) for k, v in c.differences.items()}
    return FlightComparison(
        labels=(ra.label, rb.label),
        aligned=(aligned(ra), aligned(rb)),
        means=means,
        step_counts=(len(ra.metrics), len(rb.metrics)),
        differences=diffs,
        table=table(c),
    )
