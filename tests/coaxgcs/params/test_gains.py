"""What the gain upload sends, checked against the controller config and the vehicle's table."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from coaxgcs.config import load_airframe, load_controller
from coaxgcs.contract.bounds import mpc_input_bounds
from coaxgcs.errors import ParameterError
from coaxgcs.params.encoding import f32
from coaxgcs.params.gains import APPLY_PARAM, eso_gain, eso_gain_name, gain_parameters
from coaxgcs.sitl.config import load_sitl
from coaxgcs.sitl.params import ParamTable, build_specs
from controller.eso import continuous_poles, error_matrix, extended_model
from controller.model import CoaxialAttitudeModel
from controller.params import EsoConfig


def test_plan_carries_the_config_and_the_gain_placed_on_the_ground() -> None:
    cc, af = load_controller(), load_airframe()
    plan = gain_parameters(cc, af)
    gain = eso_gain(cc, af)
    assert gain.shape == (9, 3)  # angles measured (the paper's C)
    assert plan["CTRL_TS"] == cc.sample_time_s and plan["MPC_N"] == cc.mpc.horizon
    assert [plan[f"MPC_Q{i}"] for i in range(1, 7)] == list(cc.mpc.q_diag)
    # the controller file's 8 N·m, bound by the airframe's 4/4/2 (contract.bounds)
    assert [plan[f"MPC_UMAX_{a}"] for a in "RPY"] == list(mpc_input_bounds(af, cc)) == [4, 4, 2]
    assert plan["ESO_TUNE"] == 2.0  # explicit gain: the vehicle does not place poles itself
    for r in range(9):
        for c in range(6):
            want = gain[r, c] if c < 3 else 0.0
            assert plan[eso_gain_name(r, c)] == want
    # the uploaded gain puts the observer's poles where the config asks: eig((I - L C) Phi)
    Phi = extended_model(CoaxialAttitudeModel.from_rigid_body(af.rigid_body), cc.sample_time_s)
    got = np.sort_complex(np.linalg.eigvals(error_matrix(gain, Phi, cc.eso.measured)))
    want = np.sort_complex(np.exp(continuous_poles(cc.eso) * cc.sample_time_s))
    assert np.allclose(got, want, atol=1e-6)
    assert APPLY_PARAM not in plan  # the switch comes last, separately


def test_plan_with_rates_measured_fills_six_columns() -> None:
    cc = load_controller()
    cc = dataclasses.replace(cc, eso=dataclasses.replace(cc.eso, measured="angles_and_rates"))
    plan = gain_parameters(cc, load_airframe())
    assert plan["ESO_MEAS"] == 1.0
    assert any(plan[eso_gain_name(r, 5)] != 0.0 for r in range(9))


def test_every_planned_value_is_a_parameter_the_sitl_accepts() -> None:
    """The ground's plan and the vehicle's table agree on names, types and ranges."""
    plan = gain_parameters(load_controller(), load_airframe())
    table = ParamTable(build_specs(load_sitl(), None))
    for name, value in plan.items():
        assert len(name) <= 16
        assert table.problem(name, f32(value)) is None, (name, value)
    assert APPLY_PARAM in table


def test_a_gain_that_cannot_be_placed_is_refused_before_anything_is_sent() -> None:
    cc = load_controller()
    # five times the same real pole: more than rank(C) = 3 repetitions, place_poles refuses
    poles = ((-10.0, 0.0),) * 5 + ((-20.0, 1.0), (-20.0, -1.0), (-30.0, 2.0), (-30.0, -2.0))
    bad = dataclasses.replace(cc, eso=EsoConfig(poles=poles))
    with pytest.raises(ParameterError, match="ESO gain"):
        gain_parameters(bad, load_airframe())


def test_a_horizon_beyond_the_vehicles_is_refused_before_anything_is_sent() -> None:
    """The numerics take N = 50 (simulation, off-board); the vehicle's solver does not."""
    cc = load_controller()
    long = dataclasses.replace(cc, mpc=dataclasses.replace(cc.mpc, horizon=50))
    with pytest.raises(ParameterError, match=r"controller\.mpc\.horizon: expected 1\.\.30 on "
                       "board, got 50"):  # fmt: skip
        gain_parameters(long, load_airframe())
    ok = dataclasses.replace(cc, mpc=dataclasses.replace(cc.mpc, horizon=30))
    assert gain_parameters(ok, load_airframe())["MPC_N"] == 30


def test_every_value_is_checked_against_the_contract_before_anything_is_sent() -> None:
    """A value the controller file accepts but the vehicle contract refuses (MPC_Q* up to 1e6)
    stops the plan, naming the parameter."""
    cc = load_controller()
    heavy = dataclasses.replace(cc, mpc=dataclasses.replace(cc.mpc, q_diag=(2e6,) + (1.0,) * 5))
    with pytest.raises(ParameterError, match=r"contract refuses MPC_Q1=2e\+06 out of range"):
        gain_parameters(heavy, load_airframe())
