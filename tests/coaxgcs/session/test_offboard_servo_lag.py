"""The off-board controller of an airframe whose inertia is right flies figure9's roll steps on
the SITL's plant with its servo lag and a command latency (issue 16's closed-loop check).

In process, no sockets: the SITL's own plant (:class:`coaxgcs.sitl.plant.Plant`: 1 kHz RK4,
first-order servo lag with slew limit, PWM quantized to 1 µs through its output mapping) at
1.4x the inertia of ``configs/airframe.toml``, the fan of ``configs/cards/figure9.toml``, and
the controller of :func:`offboard_controller` for an airframe with that true inertia, each
command acting 15 ms after its sample (the off-board loop's latency at load was 1-38 ms).
Before the controller took the airframe's servo lag as its input delay this loop rang up to
125 % overshoot on the 15 deg step and the flown card aborted on |rate| > 300 deg/s.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from coaxgcs.config import load_airframe, load_controller
from coaxgcs.session.offboard import offboard_controller
from coaxgcs.sitl.disturbance import DisturbanceModel, DisturbanceSpec
from coaxgcs.sitl.plant import OutputMapping, Plant
from controller.types import Measurement

SCALE = 1.4
LATENCY_MS = 15
#: figure9's roll steps after its hold: (duration s, angle deg)
STEPS = [(1.0, 0.0), (2.0, 10.0), (1.5, 0.0), (2.0, -10.0), (2.0, 5.0), (1.5, 0.0)]


def _reference_deg(t: float) -> float:
    start = 0.0
    for duration, angle in STEPS:
        if t < start + duration:
            return angle
        start += duration
    return 0.0


def _fly() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Times, roll (deg) and roll rate (deg/s) at each control instant."""
    nominal = load_airframe()
    cfg = load_controller()
    jx, jy, jz = (j * SCALE for j in nominal.rigid_body.inertia_kg_m2)
    true_j = (jx, jy, jz)
    identified = dataclasses.replace(
        nominal, rigid_body=dataclasses.replace(nominal.rigid_body, inertia_kg_m2=true_j)
    )
    ctrl = offboard_controller(identified, cfg)
    fan = DisturbanceSpec("fan", (3.0, 0.0, 0.0), gust_std_rad_s2=1.0, gust_bandwidth_hz=1.0)
    plant = Plant(true_j, nominal.actuator, 1000, DisturbanceModel(fan, 0.001, 1))
    output = OutputMapping(nominal.actuator.torque_limit_Nm, nominal.pwm)
    ctrl.reset(np.zeros(6))
    period_ms = round(cfg.sample_time_s * 1000)
    t_ms = 0
    ts, roll, rate = [], [], []
    end_ms = round(sum(d for d, _ in STEPS) * 1000)
    while t_ms < end_ms:
        x = plant.x
        ref = np.array([math.radians(_reference_deg(t_ms / 1000)), 0.0, 0.0])
        out = ctrl.step(Measurement(np.array(x[:3]), np.array(x[3:])), ref)
        pwm = output.pwm_us(tuple(float(v) for v in out.u_Nm))  # type: ignore[arg-type]
        plant.run(LATENCY_MS, t_ms / 1000)  # the previous command still acts
        plant.servo_target_Nm = output.torque_of_pwm((round(pwm[0]), round(pwm[1]), round(pwm[2])))
        plant.run(period_ms - LATENCY_MS, (t_ms + LATENCY_MS) / 1000)
        t_ms += period_ms
        ts.append(t_ms / 1000)
        roll.append(math.degrees(plant.x[0]))
        rate.append(math.degrees(plant.x[3]))
    return np.array(ts), np.array(roll), np.array(rate)


def test_the_identified_airframe_flies_figure9_steps_on_the_lagging_plant() -> None:
    t, roll, rate = _fly()
    assert np.isfinite(roll).all()
    assert float(np.abs(rate).max()) < 300.0  # the card's abort limit
    start, previous = STEPS[0][0], 0.0
    for duration, angle in STEPS[1:]:
        inside = (t > start) & (t <= start + duration)
        jump = angle - previous
        overshoot = max(0.0, float(np.max((roll[inside] - angle) * np.sign(jump)))) / abs(jump)
        assert overshoot < 0.25, (angle, overshoot)
        last = inside & (t > start + duration - 0.5)
        assert abs(float(np.mean(roll[last])) - angle) < 1.5, angle  # the fan is absorbed
        start, previous = start + duration, angle
