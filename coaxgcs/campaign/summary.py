"""``summary.json``: per controller, the pass rate, percentiles of each metric and the failures
by cause, computed from ``runs.parquet`` one controller at a time."""

from __future__ import annotations

import math
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.compute as pc  # type: ignore[import-untyped]
import pyarrow.parquet as pq  # type: ignore[import-untyped]

from coaxgcs.campaign.runs import METRICS
from controller.campaign import Campaign

PERCENTILES = (5, 25, 50, 75, 95)


def _percentiles(values: list[float | None]) -> dict[str, float | None]:
    arr = np.array([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    out: dict[str, float | None] = {f"p{p}": None for p in PERCENTILES}
    if arr.size:
        for p, v in zip(PERCENTILES, np.percentile(arr, PERCENTILES), strict=True):
            out[f"p{p}"] = float(v)
    out["defined"] = int(arr.size)
    return out


def summarize(campaign: Campaign, runs_file: Path) -> dict[str, Any]:
    """The summary document (module docstring)."""
    controllers: dict[str, Any] = {}
    cols = ["run_id", "controller", "axis", *METRICS, "status", "passed", "fail_causes"]
    for name in campaign.controllers:
        t = pq.read_table(runs_file, columns=cols, filters=[("controller", "==", name)])
        roll = t.filter(pc.equal(t["axis"], "roll"))  # one row per run carries the run outcome
        n = roll.num_rows
        passed = int(pc.sum(roll["passed"]).as_py() or 0) if n else 0
        causes: Counter[str] = Counter()
        for c in roll["fail_causes"].to_pylist():  # runs per cause (any axis)
            causes.update({cause.split(":")[0] for cause in (c or "").split(",") if cause})
        metrics: dict[str, Any] = {}
        for axis in ("roll", "pitch", "yaw"):
            ta = t.filter(pc.equal(t["axis"], axis))
            metrics[axis] = {m: _percentiles(ta[m].to_pylist()) for m in METRICS}
        statuses = Counter(roll["status"].to_pylist())
        controllers[name] = {
            "runs": n,
            "passed": passed,
            "pass_rate": passed / n if n else None,
            "status": dict(sorted(statuses.items())),
            "failures_by_cause": dict(sorted(causes.items())),
            "metrics": metrics,
        }
    return {
        "campaign": campaign.name,
        "runs": campaign.n_runs,
        "seed": campaign.seed,
        "varied": list(campaign.columns),
        "criteria": {k: v for k, v in vars(campaign.criteria).items()},
        "controllers": controllers,
    }
