"""configs/sitl.toml: the shipped file loads, bad files are refused naming file and key."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from coaxgcs.config import CONFIG_DIR
from coaxgcs.errors import ConfigError
from coaxgcs.sitl.config import load_sitl
from coaxgcs.sitl.params import ParamTable, build_specs


def test_shipped_config_loads_with_its_airframe_and_controller() -> None:
    setup = load_sitl(CONFIG_DIR / "sitl.toml")
    assert setup.sitl.plant.physics_rate_hz == 1000
    assert setup.sitl.controller.sample_time_s == pytest.approx(0.01)
    assert setup.airframe.pwm.neutral_us[0] == 1540.0
    table = ParamTable(build_specs(setup, None))
    # the MPC's bounds are clipped to the airframe's torque limits
    assert (table["MPC_UMAX_R"], table["MPC_UMAX_Y"]) == (4.0, 2.0)


@pytest.mark.parametrize(
    ("text", "key"),
    [
        ("[plant]\nphysics_rate_hz = 500\n", "plant.physics_rate_hz"),
        ("[streams]\nattitude_hz = 900.0\n", "streams.attitude_hz"),
        ('[disturbance]\nmode = "tornado"\n', "disturbance.mode"),
        ("[vehicle]\nsysid = 1\nsystem = 2\n", "vehicle.system"),
        ('airframe = "missing.toml"\n', None),
    ],
)
def test_bad_config_is_refused_naming_the_key(tmp_path: Path, text: str, key: str | None) -> None:
    path = tmp_path / "sitl.toml"
    path.write_text(text)
    with pytest.raises(ConfigError) as err:
        load_sitl(path)
    if key is not None:
        assert err.value.key == key and err.value.path == path
    else:
        assert "missing.toml" in str(err.value)


@pytest.mark.e2e  # starts a process
def test_cli_refuses_a_bad_config_before_starting(tmp_path: Path) -> None:
    path = tmp_path / "sitl.toml"
    path.write_text("[failsafe]\noffboard_timeout_ms = 1\n")
    run = subprocess.run(
        [sys.executable, "-m", "coaxgcs.cli", "sitl", "--config", str(path), "--link", "pty"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert run.returncode == 1
    assert "failsafe.offboard_timeout_ms" in run.stderr and str(path) in run.stderr
    assert "SITL READY" not in run.stdout
