"""The preflight checks that need parameter traffic (run by the flight runner's calling thread).

Each returns ``(ok, detail)``; the detail names the parameter that failed.

- ``parameters_verified``: the vehicle's airframe parameters are what the ground station
  assumes. Off-board, the normalization of SET_ACTUATOR_CONTROL_TARGET (``AF_TLIM_*``) and the
  expected PWM (``PWM_*``) come from ``configs/airframe.toml``; if the vehicle disagrees, the
  commands would mean other torques and the log's expected PWM would be wrong. The off-board
  timeout must also leave room for the control period.
- ``disturbance_set``: the SITL's disturbance parameters (``DIST_*``), set with read-back.
"""

from __future__ import annotations

from collections.abc import Mapping

from coaxgcs.link.runner import LinkRunner
from coaxgcs.params.encoding import same_value
from coaxgcs.session.card import DisturbanceRequest, StepCard
from controller.params import Airframe

#: ``DIST_MODE`` values of the SITL (README, "MAVLink contract").
DIST_MODES = {"none": 0, "constant": 2, "fan": 4}


def expected_airframe_params(airframe: Airframe) -> dict[str, float]:
    """The parameters that must equal the ground station's airframe, by name."""
    want: dict[str, float] = {}
    for i, axis in enumerate(("R", "P", "Y")):
        want[f"AF_TLIM_{axis}"] = airframe.actuator.torque_limit_Nm[i]
        want[f"PWM_NEUTRAL_{i + 1}"] = airframe.pwm.neutral_us[i]
        want[f"PWM_US_NM_{i + 1}"] = airframe.pwm.us_per_Nm[i]
    want["PWM_MIN"] = airframe.pwm.min_us
    want["PWM_MAX"] = airframe.pwm.max_us
    return want


def compare_params(
    values: Mapping[str, float], airframe: Airframe, card: StepCard, control_period_s: float
) -> tuple[bool, str]:
    """Pure part of ``parameters_verified``: the vehicle's ``values`` against the airframe."""
    problems = []
    for name, want in expected_airframe_params(airframe).items():
        got = values.get(name)
        if got is None:
            problems.append(f"{name} missing")
        elif not same_value(want, got):
            problems.append(f"{name} is {got:g}, ground station assumes {want:g}")
    if card.mode == "offboard":
        timeout = values.get("FS_OFFB_TO_MS")
        if timeout is None:
            problems.append("FS_OFFB_TO_MS missing")
        elif timeout / 1000.0 < 1.5 * control_period_s:
            problems.append(
                f"FS_OFFB_TO_MS {timeout:g} ms is shorter than 1.5 control periods "
                f"({1.5 * control_period_s * 1000:g} ms)"
            )
    if problems:
        return False, "; ".join(problems)
    n = len(expected_airframe_params(airframe))
    return (
        True,
        f"{n} airframe parameters match, off-board timeout {values.get('FS_OFFB_TO_MS')} ms",
    )


def verify_parameters(
    link: LinkRunner, airframe: Airframe, card: StepCard, control_period_s: float
) -> tuple[bool, str]:
    """Download every parameter (the log keeps the snapshot) and compare."""
    done = link.pull_params(timeout_s=30.0)
    if not done.complete:
        return False, f"parameter download incomplete: {len(done.missing)} missing"
    values = {name: pv.value for name, pv in done.values.items()}
    return compare_params(values, airframe, card, control_period_s)


def disturbance_params(request: DisturbanceRequest) -> dict[str, float]:
    """The SITL parameters for ``request``."""
    c = request.constant_rad_s2
    return {
        "DIST_MODE": float(DIST_MODES[request.kind]),
        "DIST_ROLL": c[0],
        "DIST_PITCH": c[1],
        "DIST_YAW": c[2],
        "DIST_GUST": request.gust_std_rad_s2,
        "DIST_GUST_HZ": request.gust_bandwidth_hz,
    }


def set_disturbance(link: LinkRunner, request: DisturbanceRequest) -> tuple[bool, str]:
    """Set the disturbance with read-back; fails naming the first parameter that did not take."""
    wanted = disturbance_params(request)
    results = link.set_params(wanted, timeout_s=20.0)
    failed = [done.describe() for name, done in results.items() if not done.ok]
    if failed:
        return False, "; ".join(failed)
    return True, f"{request.kind}: " + ", ".join(f"{k}={v:g}" for k, v in wanted.items())
