"""The metrics of ``coaxgcs sim --json``: one place, used by ``coaxgcs sim`` and the campaigns.

:func:`simulate_and_measure` runs a scenario and measures each controller
(:func:`controller.metrics.run_metrics`); :func:`metrics_json` is the ``--json`` object. A
campaign row (:mod:`coaxgcs.campaign.runs`) is built from the same object, so the two agree
number for number. Both are also importable from :mod:`coaxgcs.commands.sim`.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from controller.metrics import RunMetrics
    from controller.scenario import Scenario
    from controller.sim import SimResult


def _finite_or_none(v: float | None) -> float | None:
    return v if v is not None and math.isfinite(v) else None


def metrics_json(scenario: Scenario, metrics: dict[str, RunMetrics]) -> dict[str, Any]:
    """The ``--json`` object: non-finite values (a diverged run) become null."""
    controllers: dict[str, Any] = {}
    for name, m in metrics.items():
        controllers[name] = {
            "axes": {
                axis: {
                    "settling_2pct_s": _finite_or_none(a.settling_2pct_s),
                    "settling_5pct_s": _finite_or_none(a.settling_5pct_s),
                    "overshoot_pct": _finite_or_none(a.overshoot_pct),
                    "steady_state_error_rad": _finite_or_none(a.steady_state_error_rad),
                    "oscillation_amplitude_rad": _finite_or_none(a.oscillation_amplitude_rad),
                    "peak_input_Nm": _finite_or_none(a.peak_input_Nm),
                }
                for axis, a in m.axes.items()
            },
            "solver_failures": m.solver_failures,
            "step_time_us_p50": m.step_time_us_p50,
        }
    return {"scenario": scenario.name, "dt_s": scenario.dt_s, "controllers": controllers}


def simulate_and_measure(scenario: Scenario) -> tuple[dict[str, SimResult], dict[str, RunMetrics]]:
    """Run the scenario and compute each controller's metrics."""
    from controller.metrics import run_metrics
    from controller.sim import run_scenario

    results = run_scenario(scenario)
    omega = scenario.disturbance.oscillation_frequencies_rad_s()
    metrics = {
        name: run_metrics(name, r.t, r.x, r.reference_rad[0], r.u, r.ok, r.step_time_s, omega)
        for name, r in results.items()
    }
    return results, metrics
