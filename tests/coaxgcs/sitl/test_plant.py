"""The SITL's physics, servos, PWM mapping, sensors and disturbances, in process."""

from __future__ import annotations

import itertools
import math
import statistics

import numpy as np
import pytest

from coaxgcs.sitl.disturbance import DisturbanceModel, DisturbanceSpec
from coaxgcs.sitl.plant import OutputMapping, Plant, Sensor
from controller.model import CoaxialAttitudeModel
from controller.params import Actuator, PwmMapping

J = (0.0768, 0.0775, 0.0361)
NO_SERVO = Actuator(time_constant_s=0.0, rate_limit_Nm_s=(1e9, 1e9, 1e9))


def _plant(actuator: Actuator = NO_SERVO, spec: DisturbanceSpec | None = None, **kw: int) -> Plant:
    dist = DisturbanceModel(spec or DisturbanceSpec(), 1e-3, seed=3)
    return Plant(J, actuator, 1000, dist, **kw)


def test_unrolled_rk4_matches_the_model() -> None:
    spec = DisturbanceSpec(mode="constant", constant_rad_s2=(1.0, -0.5, 0.3))
    plant = _plant(spec=spec)
    x0 = (0.3, -0.2, 0.1, 1.0, -0.7, 0.4)
    u = (0.5, -0.2, 0.1)
    plant.x, plant.servo_target_Nm = x0, u
    plant.run(800, 0.0)
    model = CoaxialAttitudeModel(J)
    x = np.array(x0)
    for _ in range(800):
        x = model.rk4_step(x, np.array(u), np.array([1.0, -0.5, 0.3]), 1e-3)
    assert np.max(np.abs(x - np.array(plant.x))) < 1e-12
    assert np.max(np.abs(x - np.array(x0))) > 0.1  # it did move


def test_servo_lag_and_slew_limit() -> None:
    lag = _plant(Actuator(time_constant_s=0.02, rate_limit_Nm_s=(1e6, 1e6, 1e6)))
    lag.servo_target_Nm = (1.0, 0.0, 0.0)
    lag.run(20, 0.0)  # one time constant
    assert lag.applied_Nm[0] == pytest.approx(1 - math.exp(-1), abs=1e-9)
    slew = _plant(Actuator(time_constant_s=0.0, rate_limit_Nm_s=(50.0, 50.0, 50.0)))
    slew.servo_target_Nm = (1.0, -1.0, 0.0)
    slew.run(10, 0.0)  # 10 ms at 50 N·m/s
    assert slew.applied_Nm[:2] == pytest.approx((0.5, -0.5))
    slew.run(20, 0.01)
    assert slew.applied_Nm[:2] == pytest.approx((1.0, -1.0))


def test_pwm_mapping_and_saturation() -> None:
    out = OutputMapping((4.0, 4.0, 2.0), PwmMapping())
    assert out.pwm_us((0.0, 0.0, 0.0)) == (1540.0, 1540.0, 1540.0)
    assert out.pwm_us((1.0, -2.0, 0.5)) == (1640.0, 1340.0, 1640.0)
    # torque limit first (4 N·m -> 1940 µs), then the PWM range (yaw 2 N·m x 200 -> 1940)
    assert out.pwm_us((10.0, -10.0, 10.0)) == (1940.0, 1140.0, 1940.0)
    narrow = OutputMapping((4.0, 4.0, 2.0), PwmMapping(min_us=1400.0, max_us=1700.0))
    assert narrow.pwm_us((4.0, -4.0, 0.0)) == (1700.0, 1400.0, 1540.0)
    assert narrow.torque_of_pwm((1700.0, 1400.0, 1540.0)) == pytest.approx((1.6, -1.4, 0.0))


def test_sensor_bias_noise_and_delay() -> None:
    plant = _plant(history_steps=20)
    plant.x, plant.servo_target_Nm = (0.0, 0.0, 0.0, 1.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    sensor = Sensor(0.0, 0.0, (0.01, 0.0, 0.0), (0.0, 0.0, 0.0), seed=1)
    plant.run(100, 0.0)  # roll rate 1 rad/s: phi = 0.1 rad at 100 ms
    m = sensor.read(plant, 100)
    assert m[0] == pytest.approx(0.08 + 0.01, abs=1e-9)  # 20 ms old, plus the bias
    noisy = Sensor(0.01, 0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), seed=1)
    plant.set_history(0)
    reads = [noisy.read(plant, k)[0] - plant.x[0] for k in range(2000)]
    assert statistics.pstdev(reads) == pytest.approx(0.01, rel=0.1)
    assert noisy.read(plant, 5000) == noisy.read(plant, 5000)  # one sample per instant


def test_fan_gusts_are_band_limited_seeded_and_have_the_asked_spread() -> None:
    spec = DisturbanceSpec(mode="fan", constant_rad_s2=(3.0, 0.0, 0.0), gust_std_rad_s2=1.0,
                           gust_bandwidth_hz=2.0)  # fmt: skip
    a = [DisturbanceModel(spec, 1e-3, seed=5).sample(0.0) for _ in range(1)]
    m1, m2, m3 = (DisturbanceModel(spec, 1e-3, seed=s) for s in (5, 5, 6))
    s1 = [m1.sample(k * 1e-3)[0] for k in range(120000)]
    s2 = [m2.sample(k * 1e-3)[0] for k in range(120000)]
    s3 = [m3.sample(k * 1e-3)[0] for k in range(120000)]
    assert a and s1 == s2 and s1 != s3
    assert statistics.fmean(s1) == pytest.approx(3.0, abs=0.3)
    assert statistics.pstdev(s1) == pytest.approx(1.0, rel=0.25)
    # band-limited: successive 1 ms samples are almost equal (white noise would not be)
    steps = [abs(b - c) for b, c in itertools.pairwise(s1)]
    assert statistics.fmean(steps) < 0.02
    assert m1.sample(0.0)[1:] == (0.0, 0.0)


def test_paper_and_sinusoid_disturbances() -> None:
    paper = DisturbanceModel(DisturbanceSpec(mode="paper"), 1e-3, seed=0)
    assert paper.sample(math.pi / 2) == pytest.approx((4.0, 4.0, 4.0))
    spec = DisturbanceSpec(
        mode="sinusoid",
        constant_rad_s2=(0.5, 1.0, 0.0),
        sine_amplitude_rad_s2=2.0,
        sine_frequency_hz=0.25,
    )
    sine = DisturbanceModel(spec, 1e-3, seed=0)
    assert sine.sample(1.0) == pytest.approx((2.5, 1.0, 0.0))
    with pytest.raises(ValueError, match="mode"):
        DisturbanceSpec(mode="hurricane")
