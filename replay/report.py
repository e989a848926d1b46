"""Step metrics as a terminal table and as the CLI's JSON document."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from replay.metrics import METRIC_NAMES, RESPONSE_METRIC_NAMES, StepMetrics, summarize

#: Keys of one step in the ``--json`` document, in order (the issue's contract).
JSON_STEP_KEYS: tuple[str, ...] = ("axis", "start_s", "size_rad", *RESPONSE_METRIC_NAMES, "reason")

_HEADERS: dict[str, str] = {
    "rise_time_s": "rise s",
    "delay_s": "delay s",
    "overshoot_pct": "OS %",
    "settling_2pct_s": "ts2% s",
    "settling_5pct_s": "ts5% s",
    "steady_state_error_rad": "ess rad",
    "iae_rad_s": "IAE rad·s",
    "rms_error_rad": "RMS rad",
    "pwm_peak_us": "PWM pk µs",
    "pwm_saturated_share": "sat %",
}


def _finite_or_none(v: float | None) -> float | None:
    return v if v is not None and math.isfinite(v) else None


def step_json(m: StepMetrics) -> dict[str, Any]:
    """One step as the ``--json`` contract spells it (null where a metric has a reason)."""
    out: dict[str, Any] = {
        "axis": m.step.axis,
        "start_s": float(m.step.start_s),
        "size_rad": float(m.step.size_rad),
    }
    for k in JSON_STEP_KEYS[3:-1]:
        out[k] = _finite_or_none(m.values.get(k))
    out["reason"] = m.reason
    return out


def logs_json(
    results: Sequence[tuple[str, Sequence[StepMetrics]]],
    time_axes: Sequence[str] | None = None,
) -> dict[str, Any]:
    """``{"logs": [{"path": ..., "steps": [...]}]}`` for ``(path, metrics)`` pairs; with
    ``time_axes`` (one per log) each log also says what its ``start_s`` counts
    (``"time_axis": "card time"`` or ``"vehicle time"``)."""
    logs: list[dict[str, Any]] = []
    for k, (path, ms) in enumerate(results):
        entry: dict[str, Any] = {"path": path}
        if time_axes is not None:
            entry["time_axis"] = time_axes[k]
        entry["steps"] = [step_json(m) for m in ms]
        logs.append(entry)
    return {"logs": logs}


def _fmt(name: str, v: float | None) -> str:
    if v is None:
        return "—"
    if name == "pwm_saturated_share":
        return f"{100 * v:.1f}"
    if name == "pwm_peak_us":
        return f"{v:.0f}"
    if name == "overshoot_pct":
        return f"{v:.1f}"
    return f"{v:.3g}" if abs(v) >= 1e-3 or v == 0 else f"{v:.2e}"


#: Metrics in radians (or rad·s), shown in the table's units.
_ANGLE_METRICS = ("steady_state_error_rad", "iae_rad_s", "rms_error_rad")


def table(metrics: Sequence[StepMetrics], title: str = "", units: str = "deg") -> str:
    """A fixed-width table: one row per step, then mean and std, then the reasons; angles in
    ``units`` ("deg", as the console shows them, or "rad")."""
    if units not in ("deg", "rad"):
        raise ValueError(f"unknown units {units!r}; expected deg or rad")
    scale = 180.0 / math.pi if units == "deg" else 1.0
    sym = "°" if units == "deg" else "rad"
    headers = dict(_HEADERS)
    if units == "deg":
        headers.update(steady_state_error_rad="ess °", iae_rad_s="IAE °·s", rms_error_rad="RMS °")

    def fmt(name: str, v: float | None) -> str:
        return _fmt(name, v * scale if v is not None and name in _ANGLE_METRICS else v)

    head = ["#", "axis", "start s", f"size {sym}", *(headers[n] for n in METRIC_NAMES)]
    rows: list[list[str]] = []
    notes: list[str] = []
    for k, m in enumerate(metrics, 1):
        mark = f"{k}" + ("*" if m.reason else "")
        rows.append(
            [
                mark,
                m.step.axis,
                f"{m.step.start_s:.2f}",
                f"{m.step.size_rad * scale:+.3f}"
                if units == "rad"
                else f"{m.step.size_rad * scale:+.2f}",
                *(fmt(n, m.values.get(n)) for n in METRIC_NAMES),
            ]
        )
        if m.reason:
            notes.append(f"  *{k}: {m.reason}")
    if metrics:
        summ = summarize(metrics)
        rows.append(["mean", "", "", "", *(fmt(n, summ[n].mean) for n in METRIC_NAMES)])
        rows.append(["std", "", "", "", *(fmt(n, summ[n].std) for n in METRIC_NAMES)])
    widths = [max(len(r[c]) for r in [head, *rows]) for c in range(len(head))]
    lines = [title] if title else []
    lines.append("  ".join(h.rjust(w) for h, w in zip(head, widths, strict=True)))
    lines.extend("  ".join(c.rjust(w) for c, w in zip(r, widths, strict=True)) for r in rows)
    if not metrics:
        lines.append("  (no steps found)")
    lines.extend(notes)
    return "\n".join(lines)
