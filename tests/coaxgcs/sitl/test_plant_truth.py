"""The SITL's plant truth: a servo lag, inertia and sensor delay that may differ from the
airframe file, validated like every config value, and what the simulated vehicle really has."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from coaxgcs.config import CONFIG_DIR
from coaxgcs.errors import ConfigError
from coaxgcs.sitl.config import load_sitl
from coaxgcs.sitl.vehicle import Vehicle


def _config(tmp_path: Path, plant: str, sensors: str = "") -> Path:
    path = tmp_path / "sitl.toml"
    path.write_text(
        f'airframe = "{CONFIG_DIR / "airframe.toml"}"\n'
        f"[plant]\n{plant}\n[sensors]\n{sensors}\n"
        f'[controller]\nconfig = "{CONFIG_DIR / "controller.toml"}"\n'
    )
    return path


def _lag_of(vehicle: Vehicle) -> float:
    """The servo's time constant as the plant behaves: time to 63 % of a torque step."""
    plant = vehicle.plant
    plant.servo_target_Nm = (1.0, 0.0, 0.0)
    steps = 0
    while plant.applied_Nm[0] < 1.0 - math.exp(-1.0):
        plant.run(1, steps * plant.dt_s)
        steps += 1
    return steps * plant.dt_s


def test_shipped_config_keeps_the_airframe_lag() -> None:
    setup = load_sitl(CONFIG_DIR / "sitl.toml")
    assert setup.sitl.plant.actuator_time_constant_s is None
    assert setup.airframe.actuator.time_constant_s == 0.02
    assert _lag_of(Vehicle(setup)) == pytest.approx(0.02, abs=0.0015)


def test_true_lag_inertia_and_delay_reach_the_plant(tmp_path: Path) -> None:
    path = _config(
        tmp_path,
        "inertia_scale = [0.7, 1.4, 1.0]\nactuator_time_constant_s = 0.035",
        "delay_ms = 25",
    )
    setup = load_sitl(path)
    vehicle = Vehicle(setup)
    assert _lag_of(vehicle) == pytest.approx(0.035, abs=0.0015)
    assert vehicle.plant.inertia_kg_m2 == pytest.approx((0.0768 * 0.7, 0.0775 * 1.4, 0.0361))
    assert vehicle.plant.history is not None and len(vehicle.plant.history) == 26  # 25 steps


@pytest.mark.parametrize(
    ("plant", "problem"),
    [
        ("actuator_time_constant_s = nan", "got nan"),
        ("actuator_time_constant_s = -0.01", "expected 0..0.5 s"),
        ("actuator_time_constant_s = 0.8", "expected 0..0.5 s"),
        ('actuator_time_constant_s = "fast"', "actuator_time_constant_s"),
        ("inertia_scale = [0.7, inf, 1.0]", "expected a finite number"),
        ("inertia_scale = [0.05, 1.0, 1.0]", "expected numbers in [0.1, 10]"),
    ],
)
def test_bad_truth_is_refused_naming_the_key(tmp_path: Path, plant: str, problem: str) -> None:
    path = _config(tmp_path, plant)
    with pytest.raises(ConfigError) as err:
        load_sitl(path)
    assert str(path) in str(err.value)
    assert "plant." in str(err.value) and problem in str(err.value)
