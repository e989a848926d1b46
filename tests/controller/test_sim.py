"""The closed-loop simulator, the disturbance models and the paper-scenario acceptance."""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import pytest

from coaxgcs.config import CONFIG_DIR, load_scenario
from controller import metrics
from controller.disturbance import (
    BandLimitedGust,
    ConstantDisturbance,
    SineDisturbance,
    SumDisturbance,
    paper_disturbance,
)
from controller.model import CoaxialAttitudeModel
from controller.scenario import DisturbanceSpec, Scenario
from controller.sim import run_scenario, simulate
from controller.types import ControlOutput, Measurement

J = np.array([0.0768, 0.0775, 0.0361])
MODEL = CoaxialAttitudeModel(J)


class Constant:
    """A controller that always returns the same input (and records what it was given)."""

    def __init__(self, u: np.ndarray, ok: bool = True, Ts: float = 0.05) -> None:
        self.name = "constant"
        self.sample_time_s = Ts
        self.u = u
        self.ok = ok
        self.seen: list[Measurement] = []

    def reset(self, x0: np.ndarray) -> None:
        self.seen.clear()

    def step(self, measurement: Measurement, reference_rad: np.ndarray) -> ControlOutput:
        self.seen.append(measurement)
        return ControlOutput(u_Nm=self.u.copy(), ok=self.ok, status="solved" if self.ok else "x")


def test_open_loop_roll_is_a_double_integrator() -> None:
    """Only p nonzero: phi_dot = p, p_dot = u/Jx + d exactly, so phi = (u/Jx + d) t^2 / 2."""
    u = np.array([0.05, 0.0, 0.0])
    d = ConstantDisturbance(np.array([0.3, 0.0, 0.0]))
    r = simulate(MODEL, Constant(u), reference_rad=np.zeros(3), duration_s=1.0, disturbance=d)
    a = 0.05 / J[0] + 0.3
    np.testing.assert_allclose(r.x[:, 0], 0.5 * a * r.t**2, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(r.x[:, 3], a * r.t, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(r.x[:, [1, 2, 4, 5]], 0.0)
    assert r.t.shape == (21,) and r.u.shape == (20, 3) and r.failures == 0
    np.testing.assert_allclose(r.d, np.tile([0.3, 0.0, 0.0], (20, 1)))


def test_torque_units_are_divided_by_inertia() -> None:
    tau = ConstantDisturbance(np.array([0.0, 0.0, 0.2]), units="N_m")
    acc = ConstantDisturbance(np.array([0.0, 0.0, 0.2 / J[2]]))
    zero = Constant(np.zeros(3))
    r1 = simulate(MODEL, zero, reference_rad=np.zeros(3), duration_s=0.5, disturbance=tau)
    r2 = simulate(MODEL, zero, reference_rad=np.zeros(3), duration_s=0.5, disturbance=acc)
    np.testing.assert_allclose(r1.x, r2.x, rtol=1e-12)
    np.testing.assert_allclose(r1.d[:, 2], 0.2 / J[2])


def test_substeps_converge_to_a_fine_integration() -> None:
    """Coupled motion with a sine: 10 substeps agree with 200 to well below a microradian."""
    x0 = np.array([0.1, -0.2, 0.3, 1.0, -2.0, 3.0])
    d = SineDisturbance(np.array([2.0, 1.0, 3.0]), np.array([5.0, 3.0, 7.0]))
    kw = dict(reference_rad=np.zeros(3), duration_s=1.0, x0=x0, disturbance=d)
    fine = simulate(MODEL, Constant(np.array([0.1, 0.2, -0.1])), substeps=200, **kw)  # type: ignore[arg-type]
    ten = simulate(MODEL, Constant(np.array([0.1, 0.2, -0.1])), substeps=10, **kw)  # type: ignore[arg-type]
    assert np.max(np.abs(fine.x - ten.x)) < 1e-6


def test_measurement_and_timer_injection() -> None:
    ticks = itertools.count()
    ctrl = Constant(np.zeros(3))
    x0 = np.array([0.1, 0.2, 0.3, 0.0, 0.0, 0.0])
    r = simulate(
        MODEL,
        ctrl,
        reference_rad=np.zeros(3),
        duration_s=0.5,
        x0=x0,
        timer=lambda: next(ticks) * 1e-3,
    )
    np.testing.assert_allclose(r.step_time_s, 1e-3)  # each step spans exactly one tick
    np.testing.assert_allclose(ctrl.seen[0].angles_rad, x0[:3])
    np.testing.assert_allclose(ctrl.seen[0].rates_rad_s, x0[3:])
    assert len(ctrl.seen) == 10


def test_input_limit_and_non_finite_inputs() -> None:
    r = simulate(
        MODEL,
        Constant(np.array([5.0, -5.0, 0.5])),
        reference_rad=np.zeros(3),
        duration_s=0.2,
        input_limit_Nm=np.array([1.0, 2.0, 3.0]),
    )
    np.testing.assert_allclose(r.u, np.tile([1.0, -2.0, 0.5], (4, 1)))
    bad = simulate(
        MODEL, Constant(np.array([np.nan, 0.0, 0.0])), reference_rad=np.zeros(3), duration_s=0.2
    )
    np.testing.assert_array_equal(bad.u, 0.0)
    assert bad.failures == 4
    assert bad.status[0] == "controller returned a non-finite input"
    assert np.isfinite(bad.x).all()


def test_divergence_stops_the_run() -> None:
    r = simulate(
        MODEL, Constant(np.array([0.0, 8.0, 0.0])), reference_rad=np.zeros(3), duration_s=2.0
    )
    assert r.diverged_at_s is not None and 0.1 < r.diverged_at_s < 0.5
    k = round(r.diverged_at_s / 0.05)
    assert np.isfinite(r.x[:k]).all() and np.isnan(r.x[k:]).all()
    assert r.status[-1] == "not run: the plant diverged"
    assert metrics.settling_time(r.t, r.x[:, 1], 0.2, 0.0) is None


def test_disturbance_models() -> None:
    d = paper_disturbance()
    np.testing.assert_allclose(d(0.0), [0.0, 4.0, 4.0])
    np.testing.assert_allclose(d(math.pi / 2), [4.0, 4.0, 4.0])
    assert paper_disturbance("N_m").units == "N_m"
    with pytest.raises(ValueError, match="units"):
        SumDisturbance((ConstantDisturbance(np.zeros(3), "N_m"),), "rad_s2")
    spec = DisturbanceSpec(
        constant=(0.0, 4.0, 4.0), sine_amplitude=(4.0, 0.0, 0.0), sine_freq_rad_s=(1.0, 2.0, 3.0)
    )
    for t in (0.0, 0.7, 3.1):
        np.testing.assert_allclose(spec.build()(t), d(t))
    assert spec.oscillation_frequency_rad_s() == 1.0
    assert DisturbanceSpec().oscillation_frequency_rad_s() == 0.0


def test_gust_is_reproducible_band_limited_and_has_its_std() -> None:
    g = BandLimitedGust(np.array([1.0, 0.5, 0.0]), bandwidth_rad_s=4.0, seed=7, n_components=64)
    t = np.arange(0.0, 2000.0, 0.05)
    sig = np.array([g(tt) for tt in t])
    again = BandLimitedGust(np.array([1.0, 0.5, 0.0]), bandwidth_rad_s=4.0, seed=7, n_components=64)
    np.testing.assert_array_equal(sig[:50], np.array([again(tt) for tt in t[:50]]))
    other = BandLimitedGust(np.array([1.0, 0.5, 0.0]), bandwidth_rad_s=4.0, seed=8, n_components=64)
    assert not np.allclose(sig[:50, 0], [other(tt)[0] for tt in t[:50]])
    np.testing.assert_allclose(sig.std(axis=0), [1.0, 0.5, 0.0], rtol=0.1, atol=1e-12)
    spectrum = np.abs(np.fft.rfft(sig[:, 0])) ** 2
    omega = 2 * math.pi * np.fft.rfftfreq(t.size, 0.05)
    assert spectrum[omega > 4.2].sum() < 1e-3 * spectrum.sum()


@pytest.fixture(scope="module")
def paper_runs() -> tuple[Scenario, dict[str, object]]:
    """8 s of the paper's disturbance study (the CLI runs the full 20 s)."""
    sc = load_scenario(CONFIG_DIR / "scenarios" / "paper-disturbance.toml")
    sc = dataclasses.replace(sc, duration_s=8.0, controllers=("proposed", "model_based_mpc"))
    return sc, dict(run_scenario(sc))


def test_proposed_is_offset_free_and_settles(paper_runs) -> None:  # type: ignore[no-untyped-def]
    sc, runs = paper_runs
    r = runs["proposed"]
    assert r.failures == 0
    # offset (the constant term of the fit at the sine's frequency) on the axes with d = 4
    for i in (1, 2):
        offset, _b, _c = metrics.oscillation_fit(r.t, r.error_rad[:, i], 1.0)
        assert abs(offset) < 1e-3
    for i in (0, 2):
        ts = metrics.settling_time(r.t, r.x[:, i], sc.reference_rad[i], 0.0, 0.05)
        assert ts is not None and ts < 1.5
    assert metrics.settling_time(r.t, r.x[:, 1], sc.reference_rad[1], 0.0, 0.05) is not None
    assert np.all(np.abs(r.u) <= 8.0 + 1e-9)


def test_proposed_settles_within_1_2_s_on_every_axis(paper_runs) -> None:  # type: ignore[no-untyped-def]
    """Issue 15's target for the default ESO gain: with YT's gain pitch took 16.4 s (the roll
    sine leaked into pitch's estimate); the axis-assigned gain keeps it out."""
    sc, runs = paper_runs
    r = runs["proposed"]
    for i in range(3):
        ts = metrics.settling_time(r.t, r.x[:, i], sc.reference_rad[i], 0.0, 0.05)
        assert ts is not None and ts <= 1.2, (i, ts)


def test_delayed_and_noisy_measurements() -> None:
    from controller.sim import MeasurementModel

    u = np.array([0.05, 0.0, 0.0])
    exact = simulate(MODEL, Constant(u), reference_rad=np.zeros(3), duration_s=1.0)
    ctrl = Constant(u)
    delayed = simulate(
        MODEL,
        ctrl,
        reference_rad=np.zeros(3),
        duration_s=1.0,
        measurement=MeasurementModel(delay_s=0.1),
    )
    np.testing.assert_allclose(delayed.x, exact.x)  # the plant is the same
    seen = np.array([m.angles_rad[0] for m in ctrl.seen])
    # 0.1 s = 2 samples: the controller sees the state of two samples ago (the start before t=0)
    np.testing.assert_allclose(seen[2:], exact.x[:-3, 0], atol=1e-12)
    np.testing.assert_allclose(seen[:2], 0.0)
    ctrl = Constant(u)
    simulate(
        MODEL,
        ctrl,
        reference_rad=np.zeros(3),
        duration_s=0.5,
        measurement=MeasurementModel(delay_s=0.0125),  # between integration steps
    )
    half = np.array([m.angles_rad[0] for m in ctrl.seen])
    # The state at t_k - 0.0125, half-way between two 5 ms integration steps: the mean of the
    # exact phi = a t^2 / 2 there (RK4 is exact for this double integrator).
    a = 0.05 / J[0]
    tk = np.arange(1, 10) * 0.05 - 0.0125
    want = 0.25 * a * ((tk - 0.0025) ** 2 + (tk + 0.0025) ** 2)
    np.testing.assert_allclose(half[1:], want, atol=1e-12)
    runs = []
    for _ in range(2):
        ctrl = Constant(np.zeros(3))
        simulate(
            MODEL,
            ctrl,
            reference_rad=np.zeros(3),
            duration_s=20.0,
            measurement=MeasurementModel(noise_std=(0.01, 0.0, 0.0, 0.2, 0.0, 0.0), seed=5),
        )
        runs.append(np.array([[*m.angles_rad, *m.rates_rad_s] for m in ctrl.seen]))
    np.testing.assert_array_equal(runs[0], runs[1])  # seeded
    assert abs(runs[0][:, 0].std() - 0.01) < 0.002 and abs(runs[0][:, 3].std() - 0.2) < 0.04
    np.testing.assert_array_equal(runs[0][:, [1, 2, 4, 5]], 0.0)


def test_plant_inertia_scale_changes_the_plant_not_the_controller() -> None:
    sc = Scenario(duration_s=1.0, controllers=("smc",), disturbance=DisturbanceSpec())
    nominal = run_scenario(sc)["smc"]
    heavy = run_scenario(dataclasses.replace(sc, plant_inertia_scale=(2.0, 1.0, 1.0)))["smc"]
    # The same first input (the controller is unchanged), half the roll acceleration.
    np.testing.assert_allclose(heavy.u[0], nominal.u[0])
    assert 0.4 < heavy.x[1, 3] / nominal.x[1, 3] < 0.6


def test_model_based_mpc_shows_an_offset(paper_runs) -> None:  # type: ignore[no-untyped-def]
    _sc, runs = paper_runs
    r = runs["model_based_mpc"]
    pitch, *_ = metrics.oscillation_fit(r.t, r.error_rad[:, 1], 1.0)
    yaw, *_ = metrics.oscillation_fit(r.t, r.error_rad[:, 2], 1.0)
    # d = +4 rad/s² pushes each angle past its reference: positive errors, both well visible
    assert pitch > 0.02
    assert yaw > 0.05
    roll_amp = metrics.oscillation_amplitude(r.t, r.error_rad[:, 0], 1.0)
    prop_amp = metrics.oscillation_amplitude(
        runs["proposed"].t, runs["proposed"].error_rad[:, 0], 1.0
    )
    assert roll_amp > 3 * prop_amp


def test_rk4_step_matches_the_model_for_a_constant_disturbance() -> None:
    from controller.sim import rk4_time_varying

    x0 = np.array([0.1, -0.2, 0.3, 1.0, -2.0, 3.0])
    u, d = np.array([0.1, 0.2, -0.1]), np.array([1.0, -2.0, 0.5])
    np.testing.assert_allclose(
        rk4_time_varying(MODEL, x0, u, lambda _t: d, 0.3, 0.005),
        MODEL.rk4_step(x0, u, d, 0.005),
        rtol=1e-14,
        atol=1e-15,
    )


def test_scenario_gust_is_part_of_the_built_disturbance() -> None:
    spec = DisturbanceSpec(constant=(1.0, 0.0, 0.0), gust_std=(0.0, 0.5, 0.0), gust_seed=3)
    d = spec.build()
    samples = np.array([d(t) for t in np.arange(0.0, 200.0, 0.1)])
    np.testing.assert_allclose(samples[:, 0], 1.0)  # no gust on roll
    assert 0.35 < samples[:, 1].std() < 0.65
    np.testing.assert_array_equal(samples[:20], [spec.build()(t) for t in np.arange(0.0, 2.0, 0.1)])
