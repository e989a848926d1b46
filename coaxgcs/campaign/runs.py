"""One campaign run: simulate each controller of a :class:`~controller.campaign.RunSpec` and
turn it into rows (one per controller and axis).

The metrics are ``coaxgcs sim --json``'s, computed by the same functions
(:func:`coaxgcs.sim_measure.simulate_and_measure` and :func:`~coaxgcs.sim_measure.metrics_json`),
so a campaign row and ``coaxgcs sim`` on the run's scenario agree number for number. A
controller whose run raises, or gives a non-finite metric where a finite one is required, is a
row with its status and error, never an exception out of here: the campaign goes on.

Pure apart from the controllers' own step timing (``step_time_us_p50``, the one wall-clock
column, which no criterion uses and no comparison between backends includes).
"""

from __future__ import annotations

import math
from typing import Any

from controller.campaign import AXES, AxisOutcome, Campaign, RunSpec, failure_causes, scenario_for

#: The metric columns, in ``coaxgcs sim --json``'s order.
METRICS = (
    "settling_2pct_s",
    "settling_5pct_s",
    "overshoot_pct",
    "steady_state_error_rad",
    "oscillation_amplitude_rad",
    "peak_input_Nm",
)
#: Columns that depend on the machine's clock, not on the run.
TIMING_COLUMNS = ("step_time_us_p50",)


def _finite_or_none(v: Any) -> float | None:
    return float(v) if isinstance(v, int | float) and math.isfinite(v) else None


def run_rows(campaign: Campaign, spec: RunSpec) -> list[dict[str, Any]]:
    """Every row of run ``spec``: controllers in the campaign's order, axes roll, pitch, yaw."""
    from coaxgcs.sim_measure import metrics_json, simulate_and_measure

    rows: list[dict[str, Any]] = []
    for controller in campaign.controllers:
        common: dict[str, Any] = {
            "run_id": spec.index,
            "seed": spec.seed,
            "controller": controller,
            **spec.values,
        }
        try:
            scenario = scenario_for(campaign, spec, controller)
            results, metrics = simulate_and_measure(scenario)
            doc = metrics_json(scenario, metrics)
            (name,) = doc["controllers"]
            entry = doc["controllers"][name]
            diverged = results[name].diverged_at_s is not None
            failures = int(entry["solver_failures"])
            axes = {a: AxisOutcome(**entry["axes"][a]) for a in AXES}
            steps = {a: scenario.reference_rad[i] - scenario.x0[i] for i, a in enumerate(AXES)}
            causes = failure_causes(campaign.criteria, axes, failures, diverged, steps)
            for a in AXES:
                m = entry["axes"][a]
                rows.append(
                    {
                        **common,
                        "axis": a,
                        "step_rad": steps[a],
                        **{k: _finite_or_none(m[k]) for k in METRICS},
                        "solver_failures": failures,
                        "diverged": diverged,
                        "step_time_us_p50": _finite_or_none(entry["step_time_us_p50"]),
                        "status": "diverged" if diverged else "ok",
                        "error": None,
                        "passed": not causes,
                        "fail_causes": ",".join(causes),
                    }
                )
        except Exception as exc:  # any failure of one run is data, not fatal
            message = f"{type(exc).__name__}: {exc}"
            for a in AXES:
                rows.append(
                    {
                        **common,
                        "axis": a,
                        "step_rad": None,
                        **{k: None for k in METRICS},
                        "solver_failures": None,
                        "diverged": None,
                        "step_time_us_p50": None,
                        "status": "error",
                        "error": message[:500],
                        "passed": False,
                        "fail_causes": "error",
                    }
                )
    return rows
