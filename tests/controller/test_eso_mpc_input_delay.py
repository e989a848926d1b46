"""The ESO + MPC with a known input delay (``input_delay_s``): the Smith-predictor carry.

The scenario that showed the need (issue 16's closed-loop check): a model of the *right*
inertia (1.4x Table 1) at Ts = 0.05 s has little delay margin; here 40 ms of measurement delay
(for the loop the same as 40 ms of input delay) on the exact plant of Eq. (3).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from controller.eso_mpc import EsoMpcController
from controller.model import CoaxialAttitudeModel
from controller.params import ControllerConfig
from controller.sim import MeasurementModel, SimResult, simulate

J_TRUE = np.array([0.0768, 0.0775, 0.0361]) * 1.4
DELAY_S = 0.04


def _cfg() -> ControllerConfig:
    cfg = ControllerConfig()
    mpc = dataclasses.replace(cfg.mpc, input_limit_Nm=(4.0, 4.0, 2.0))
    return dataclasses.replace(cfg, mpc=mpc)


def _reference(t: float) -> np.ndarray:
    """Roll 0 -> 10 deg at 0.5 s -> -5 deg at 2.5 s (a 15 deg jump, as figure9's step 4)."""
    roll = 0.0 if t < 0.5 else (10.0 if t < 2.5 else -5.0)
    return np.array([math.radians(roll), 0.0, 0.0])


def _fly(input_delay_s: float) -> SimResult:
    model = CoaxialAttitudeModel(J_TRUE)
    ctrl = EsoMpcController(model, _cfg(), input_delay_s=input_delay_s)
    return simulate(
        model,
        ctrl,
        reference_rad=_reference,
        duration_s=4.5,
        measurement=MeasurementModel(delay_s=DELAY_S),
        input_limit_Nm=(4.0, 4.0, 2.0),
    )


def _worst_overshoot_pct(r: SimResult) -> float:
    phi = np.degrees(r.x[:, 0])
    first = (r.t >= 0.5) & (r.t < 2.5)
    second = r.t >= 2.5
    return max(
        max(0.0, float(phi[first].max()) - 10.0) / 10.0 * 100.0,
        max(0.0, -5.0 - float(phi[second].min())) / 15.0 * 100.0,
    )


def test_the_delay_compensated_loop_tracks_where_the_uncompensated_one_rings() -> None:
    plain = _fly(0.0)
    carried = _fly(DELAY_S)
    assert plain.diverged_at_s is None and carried.diverged_at_s is None
    # Without the carry the loop is near its margin: it overshoots the steps by far.
    assert _worst_overshoot_pct(plain) > 50.0
    assert _worst_overshoot_pct(carried) < 10.0
    assert math.degrees(float(np.abs(carried.x[:, 3]).max())) < 100.0
    # and it still settles on the reference
    assert abs(math.degrees(float(carried.x[-1, 0])) + 5.0) < 0.5
    assert carried.failures == 0


def test_a_delay_shorter_than_a_period_and_one_longer_both_work() -> None:
    model = CoaxialAttitudeModel(J_TRUE)
    for delay in (0.02, 0.07):
        ctrl = EsoMpcController(model, _cfg(), input_delay_s=delay)
        r = simulate(
            model,
            ctrl,
            reference_rad=_reference,
            duration_s=4.5,
            measurement=MeasurementModel(delay_s=delay),
            input_limit_Nm=(4.0, 4.0, 2.0),
        )
        assert r.diverged_at_s is None
        assert _worst_overshoot_pct(r) < 15.0, delay


@pytest.mark.parametrize("bad", [-0.01, math.nan, math.inf, 11.0])
def test_a_bad_input_delay_is_refused(bad: float) -> None:
    with pytest.raises(ValueError, match="input_delay_s"):
        EsoMpcController(CoaxialAttitudeModel(J_TRUE), _cfg(), input_delay_s=bad)
