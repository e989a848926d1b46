"""Two or more runs side by side: steps aligned at their start and overlaid, the metrics of
each run next to each other, and the parameters that differ between the runs.

Responses are overlaid normalized, ``(y - y0) / (r - y0)``, so steps of different sizes and
signs share one axis (1 is the reference, 0 where the step started).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from replay.errors import LogWriteError
from replay.figures import DPI, FORMATS
from replay.flightlog import FlightLog, FloatArray, axis_index
from replay.metrics import METRIC_NAMES, StepMetrics, Summary, analyze, summarize

#: Metadata records whose values are compared between runs (name -> str map each).
COMPARED_METADATA = ("coaxgcs.params", "coaxgcs.controller_config", "coaxgcs.card")


@dataclass(frozen=True)
class Run:
    """One log of a comparison, with its steps' metrics and their summary."""

    label: str
    log: FlightLog
    metrics: list[StepMetrics]
    summary: dict[str, Summary]


@dataclass(frozen=True)
class Comparison:
    """Runs of the same axis and the parameter values that differ between them."""

    axis: str
    runs: list[Run]
    differences: dict[str, list[str | None]]  # "record.key" -> value per run (None: absent)


def _labels(logs: Sequence[FlightLog]) -> list[str]:
    names = [log.path.name for log in logs]
    if len(set(names)) == len(names):
        return names
    return [str(log.path) for log in logs]


def parameter_differences(logs: Sequence[FlightLog]) -> dict[str, list[str | None]]:
    """Every metadata value (of :data:`COMPARED_METADATA`) that is not the same in all logs."""
    flat: list[dict[str, str]] = []
    for log in logs:
        values: dict[str, str] = {}
        for record in COMPARED_METADATA:
            for k, v in log.metadata.get(record, {}).items():
                values[f"{record.removeprefix('coaxgcs.')}.{k}"] = v
        flat.append(values)
    keys = sorted({k for f in flat for k in f})
    diffs: dict[str, list[str | None]] = {}
    for k in keys:
        row = [f.get(k) for f in flat]
        if len(set(row)) > 1:
            diffs[k] = row
    return diffs


def compare(
    logs: Sequence[FlightLog],
    axis: str = "roll",
    metrics: Sequence[list[StepMetrics]] | None = None,
) -> Comparison:
    """Analyse ``axis`` in every log and collect what differs.

    ``metrics``, one list per log, reuses an analysis already made (``analyze(log, axis)``).
    """
    if len(logs) < 2:
        raise ValueError(f"a comparison needs two or more logs, got {len(logs)}")
    if metrics is not None and len(metrics) != len(logs):
        raise ValueError(f"expected metrics for {len(logs)} logs, got {len(metrics)}")
    runs = []
    for k, (label, log) in enumerate(zip(_labels(logs), logs, strict=True)):
        ms = list(metrics[k]) if metrics is not None else analyze(log, axis)
        runs.append(Run(label, log, ms, summarize(ms)))
    return Comparison(axis, runs, parameter_differences(logs))


def aligned_steps(run: Run) -> list[tuple[FloatArray, FloatArray]]:
    """Each step of ``run`` as (time from its start, normalized response)."""
    i = axis_index(run.metrics[0].step.axis) if run.metrics else 0
    out = []
    for m in run.metrics:
        s = m.step
        y = run.log.angle_rad[s.i_start : s.i_end, i]
        before = run.log.angle_rad[max(0, s.i_start - 4) : s.i_start + 1, i]
        y0 = float(np.nanmedian(before)) if np.isfinite(before).any() else float("nan")
        size = s.final_rad - y0
        if not np.isfinite(size) or size == 0:
            continue
        out.append((run.log.t_s[s.i_start : s.i_end] - s.start_s, (y - y0) / size))
    return out


def _cell(s: Summary) -> str:
    if s.mean is None:
        return "—"
    if s.std is None:
        return f"{s.mean:.3g}"
    return f"{s.mean:.3g} ± {s.std:.2g}"


def table(c: Comparison) -> str:
    """Metrics (mean ± std over each run's steps) side by side, then the differences."""
    head = ["metric", *(f"{r.label} (n={len(r.metrics)})" for r in c.runs)]
    rows = [[name, *(_cell(r.summary[name]) for r in c.runs)] for name in METRIC_NAMES]
    widths = [max(len(x[k]) for x in [head, *rows]) for k in range(len(head))]
    lines = [f"comparison of {len(c.runs)} runs, {c.axis} steps"]
    lines.append("  ".join(h.ljust(w) for h, w in zip(head, widths, strict=True)))
    lines += ["  ".join(x.ljust(w) for x, w in zip(r, widths, strict=True)) for r in rows]
    if c.differences:
        lines.append("parameters that differ:")
        for key, vals in c.differences.items():
            shown = ", ".join(
                f"{r.label}={v if v is not None else '(absent)'}"
                for r, v in zip(c.runs, vals, strict=True)
            )
            lines.append(f"  {key}: {shown}")
    else:
        lines.append("parameters that differ: none (or no parameter snapshot in the logs)")
    return "\n".join(lines)


def write_compare_figure(
    c: Comparison, out_dir: Path | str, formats: Sequence[str] = FORMATS, stem: str = "compare"
) -> list[Path]:
    """Overlaid normalized step responses, one colour per run; returns the files written."""
    fig = Figure(figsize=(7.0, 4.5), layout="constrained")
    ax = fig.subplots()
    colors = [f"C{k}" for k in range(10)]
    for k, run in enumerate(c.runs):
        for j, (t, y) in enumerate(aligned_steps(run)):
            ax.plot(
                t, y, color=colors[k % 10], lw=1.0, alpha=0.8, label=run.label if j == 0 else None
            )
    ax.axhline(1.0, color="0.4", lw=0.8, ls="--", label="reference")
    for band in (0.98, 1.02):
        ax.axhline(band, color="0.7", lw=0.5, ls=":")
    ax.set_xlabel("time from step start (s)")
    ax.set_ylabel(f"normalized {c.axis} response (1 = reference)")
    ax.set_title(f"{c.axis} steps aligned at their start", loc="left", fontsize=10)
    ax.grid(True, lw=0.3, alpha=0.6)
    ax.legend(fontsize=7)
    out = Path(out_dir)
    written = []
    try:
        out.mkdir(parents=True, exist_ok=True)
        for fmt in formats:
            p = out / f"{stem}_{c.axis}.{fmt}"
            fig.savefig(p, format=fmt, dpi=DPI)
            written.append(p)
    except OSError as exc:
        raise LogWriteError(out, f"cannot write the comparison figure: {exc.strerror}") from None
    return written
