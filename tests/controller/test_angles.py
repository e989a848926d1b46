"""Angles wrapped to one turn."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controller.angles import wrap_pi, wrap_pi_array


@pytest.mark.parametrize(
    ("angle", "wrapped"),
    [(0.0, 0.0), (3.0, 3.0), (math.pi + 0.1, -math.pi + 0.1), (-7.0, -7.0 + math.tau)],
)
def test_a_float_comes_back_within_half_a_turn(angle: float, wrapped: float) -> None:
    assert wrap_pi(angle) == pytest.approx(wrapped)
    assert wrap_pi_array([angle])[0] == pytest.approx(wrapped)


def test_non_finite_values_pass_through() -> None:
    assert math.isnan(wrap_pi(math.nan)) and wrap_pi(math.inf) == math.inf
    assert np.isnan(wrap_pi_array([math.nan])).all()
    # a difference across ±180° is the short way round
    assert wrap_pi(math.radians(-179.0) - math.radians(179.0)) == pytest.approx(math.radians(2.0))
