"""controller.campaign: runs are pure functions of the campaign and their index."""

from __future__ import annotations

import dataclasses

import pytest

from controller.campaign import (
    AxisOutcome,
    Campaign,
    Criteria,
    GridParameter,
    RandomParameter,
    failure_causes,
    run_spec,
    run_specs,
    scenario_for,
)
from controller.params import InvalidParameter
from controller.scenario import Scenario


def _campaign(**kw: object) -> Campaign:
    base = dict(
        name="t",
        base=Scenario(duration_s=1.0),
        controllers=("proposed",),
        runs=5,
        seed=3,
        random=(
            RandomParameter("inertia_scale", "uniform", low=0.7, high=1.3),
            RandomParameter("delay_s", "choice", values=(0.0, 0.01, 0.02)),
        ),
    )
    base.update(kw)
    return Campaign(**base)  # type: ignore[arg-type]


def test_a_run_does_not_depend_on_the_others_or_their_order() -> None:
    c = _campaign()
    forward = [run_spec(c, i) for i in range(5)]
    backward = [run_spec(c, i) for i in reversed(range(5))][::-1]
    assert forward == backward
    assert len({s.seed for s in forward}) == 5
    # More runs in the campaign: the first five are the same runs.
    assert [run_spec(dataclasses.replace(c, runs=50), i) for i in range(5)] == forward
    # Another campaign seed: other values.
    assert run_spec(dataclasses.replace(c, seed=4), 0).values != forward[0].values
    for s in forward:
        assert 0.7 <= s.values["inertia_scale.roll"] <= 1.3
        assert s.values["delay_s"] in (0.0, 0.01, 0.02)


def test_skip_leaves_out_the_done_runs() -> None:
    assert [s.index for s in run_specs(_campaign(), skip={1, 3})] == [0, 2, 4]


def test_grid_is_row_major_with_repeats_inner() -> None:
    c = _campaign(
        runs=2,
        random=(),
        grid=(
            GridParameter("x0_angle_rad", (-1.0, 1.0), axes=("roll",)),
            GridParameter("dt_s", (0.05, 0.1, 0.2)),
        ),
    )
    assert c.n_runs == 12
    got = [(s.values["x0_angle_rad.roll"], s.values["dt_s"]) for s in run_specs(c)]
    assert got[:6] == [(-1.0, 0.05)] * 2 + [(-1.0, 0.1)] * 2 + [(-1.0, 0.2)] * 2
    assert got[6] == (1.0, 0.05) and got[-1] == (1.0, 0.2)


def test_scenario_carries_every_value() -> None:
    c = _campaign(
        controllers=("eso_ltv_mpc/riccati",),
        random=(),
        grid=(
            GridParameter("x0_angle_rad", (0.3,), axes=("pitch",)),
            GridParameter("input_limit_Nm", (2.0,), axes=("yaw",)),
            GridParameter("dt_s", (0.1,)),
            GridParameter("delay_s", (0.02,)),
            GridParameter("inertia_scale", (1.2,), axes=("roll",)),
        ),
    )
    spec = run_spec(c, 0)
    s = scenario_for(c, spec, "eso_ltv_mpc/riccati")
    assert s.controllers == ("eso_ltv_mpc",) and s.controller.ltv_mpc.terminal == "riccati"
    assert s.x0[1] == 0.3 and s.controller.mpc.input_limit_Nm == (8.0, 8.0, 2.0)
    assert s.dt_s == 0.1 and s.controller.sample_time_s == 0.1
    assert s.measurement.delay_s == 0.02 and s.measurement.seed == spec.seed
    assert s.plant_inertia_scale == (1.2, 1.0, 1.0)


def test_values_that_make_an_invalid_scenario_raise_for_the_run_only() -> None:
    c = _campaign(random=(), grid=(GridParameter("x0_angle_rad", (1.55,), axes=("pitch",)),))
    with pytest.raises(InvalidParameter, match="x0"):
        scenario_for(c, run_spec(c, 0), "proposed")


def test_failure_causes() -> None:
    good = AxisOutcome(1.0, 0.5, 1.0, 0.001, 0.001, 1.0)
    slow = dataclasses.replace(good, settling_5pct_s=None)
    crit = Criteria(settling_5pct_s_max=1.0, steady_state_error_rad_max=0.01, solver_failures_max=0)
    axes = {"roll": good, "pitch": good, "yaw": good}
    assert failure_causes(crit, axes, 0, False) == []
    assert failure_causes(crit, {**axes, "pitch": slow}, 2, True) == [
        "diverged",
        "settling_5pct_s:pitch",
        "solver_failures",
    ]
    assert failure_causes(Criteria(solver_failures_max=None), axes, 9, False) == []
    # No step on pitch (x0 = reference): its settling time is undefined and not judged.
    steps = {"roll": 0.5, "pitch": 0.0, "yaw": 0.4}
    assert failure_causes(crit, {**axes, "pitch": slow}, 0, False, steps) == []
    assert failure_causes(crit, {**axes, "roll": slow}, 0, False, steps) == ["settling_5pct_s:roll"]
