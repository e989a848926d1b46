"""The one quaternion-to-Euler conversion against scipy's Rotation, normalization included."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from controller.quaternion import euler_from_quaternion


def _scipy_euler(q_wxyz: np.ndarray) -> np.ndarray:
    # scipy takes [x, y, z, w]; intrinsic Z-Y'-X'' ("ZYX") gives yaw, pitch, roll.
    ypr = Rotation.from_quat(q_wxyz[..., [1, 2, 3, 0]]).as_euler("ZYX")
    return ypr[..., ::-1]


def test_matches_scipy_on_random_rotations() -> None:
    rng = np.random.default_rng(11)
    q = Rotation.random(500, random_state=rng).as_quat()[:, [3, 0, 1, 2]]
    got = euler_from_quaternion(q)
    assert got.shape == (500, 3)
    np.testing.assert_allclose(got, _scipy_euler(q), atol=1e-9)


def test_one_quaternion_gives_one_triple() -> None:
    q = np.array([0.9, 0.1, -0.3, 0.2])
    q /= np.linalg.norm(q)
    got = euler_from_quaternion(q)
    assert got.shape == (3,)
    np.testing.assert_allclose(got, _scipy_euler(q), atol=1e-12)


def test_normalizes_before_converting() -> None:
    rng = np.random.default_rng(3)
    unit = Rotation.random(50, random_state=rng).as_quat()[:, [3, 0, 1, 2]]
    scales = rng.uniform(0.2, 5.0, size=(50, 1))
    np.testing.assert_allclose(
        euler_from_quaternion(unit * scales), euler_from_quaternion(unit), atol=1e-12
    )
    # Unnormalized, the old recorder formula would read roll 0.5 rad as about 0.32 rad here.
    q = 0.8 * np.array([np.cos(0.25), np.sin(0.25), 0.0, 0.0])
    assert euler_from_quaternion(q)[0] == pytest.approx(0.5, abs=1e-12)


def test_pitch_near_ninety_degrees_stays_finite() -> None:
    # float32 rounding pushes |q| a little above 1: asin's argument must be clipped after
    # normalizing, not fed 1.0000001.
    half = np.pi / 4
    q = np.array([np.cos(half), 0.0, np.sin(half), 0.0], dtype=np.float32).astype(np.float64)
    q *= 1.0 + 1e-7
    roll, pitch, yaw = euler_from_quaternion(q)
    assert pitch == pytest.approx(np.pi / 2, abs=1e-3)
    assert np.isfinite([roll, pitch, yaw]).all()


def test_zero_and_non_finite_quaternions_are_nan_rows() -> None:
    q = np.array([[1.0, 0, 0, 0], [0.0, 0, 0, 0], [np.nan, 0, 0, 1], [np.inf, 0, 0, 0]])
    got = euler_from_quaternion(q)
    np.testing.assert_array_equal(got[0], [0.0, 0.0, 0.0])
    assert np.isnan(got[1:]).all()


def test_wrong_shape_is_refused() -> None:
    with pytest.raises(ValueError, match=r"expected shape \(4,\) or \(n, 4\)"):
        euler_from_quaternion([1.0, 0.0, 0.0])


def test_one_at_a_time_agrees_with_many_at_once() -> None:
    rng = np.random.default_rng(5)
    q = Rotation.random(200, random_state=rng).as_quat()[:, [3, 0, 1, 2]]
    q *= rng.uniform(0.5, 2.0, size=(200, 1))
    q[7] = 0.0
    many = euler_from_quaternion(q)
    one = np.array([euler_from_quaternion(row) for row in q])
    np.testing.assert_allclose(one, many, atol=1e-14)
    assert np.isnan(one[7]).all() and np.isnan(many[7]).all()
