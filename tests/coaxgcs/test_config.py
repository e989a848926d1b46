"""Every file in configs/ loads; each bad file under data/bad_configs/ is refused clearly."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

from coaxgcs.config import CONFIG_DIR, load_airframe, load_controller, load_scenario
from coaxgcs.errors import ConfigError
from controller.params import ControllerConfig
from controller.scenario import CONTROLLER_NAMES

BAD = Path(__file__).parent / "data" / "bad_configs"


def _loader(path: Path):  # type: ignore[no-untyped-def]
    rel = path.relative_to(CONFIG_DIR)
    if rel == Path("airframe.toml"):
        return load_airframe
    if len(rel.parts) == 1 and rel.name.startswith("controller"):
        return load_controller  # controller.toml and its variants (controller-sysid.toml)
    if rel == Path("sitl.toml"):
        from coaxgcs.sitl.config import load_sitl

        return load_sitl
    if rel.parts[0] == "scenarios":
        return load_scenario
    if rel.parts[0] == "campaigns":
        from coaxgcs.campaign.spec import load_campaign

        return load_campaign
    if rel.parts[0] == "cards":
        from coaxgcs.session.card import load_card

        return load_card
    return None


ALL_CONFIGS = sorted(CONFIG_DIR.rglob("*.toml"))


@pytest.mark.parametrize("path", ALL_CONFIGS, ids=lambda p: str(p.relative_to(CONFIG_DIR)))
def test_every_config_file_loads(path: Path) -> None:
    loader = _loader(path)
    assert loader is not None, f"no loader known for {path}: add it to this test"
    assert loader(path) is not None


def test_the_paper_scenarios_say_what_the_paper_says() -> None:
    dist = load_scenario(CONFIG_DIR / "scenarios" / "paper-disturbance.toml")
    assert dist.controllers == CONTROLLER_NAMES
    assert dist.reference_rad == (0.5, 0.2, 0.4)
    assert dist.disturbance.constant == (0.0, 4.0, 4.0)
    assert dist.disturbance.sine_amplitude == (4.0, 0.0, 0.0)
    assert dist.disturbance.sine_freq_rad_s[0] == 1.0
    assert dist.disturbance.units == "rad_s2"
    init = load_scenario(CONFIG_DIR / "scenarios" / "paper-initial-state.toml")
    assert init.dt_s == 0.05 and init.controller.sample_time_s == 0.05
    assert init.x0 == (-0.15, -0.05, 0.0, 0.0, 0.0, 0.0)
    assert init.controllers == ("proposed", "eso_ltv_mpc")
    assert init.disturbance.build()(1.0).tolist() == [0.0, 0.0, 0.0]


def test_scenario_overrides_merge_onto_the_defaults(tmp_path: Path) -> None:
    f = tmp_path / "s.toml"
    f.write_text(
        "dt_s = 0.01\n[controller.mpc]\ninput_limit_Nm = [2.0, 2.0, 2.0]\n"
        "[airframe.rigid_body]\nmass_kg = 3.0\n"
    )
    s = load_scenario(f)
    base = load_controller()
    assert s.name == "s"
    assert s.controller.sample_time_s == 0.01  # dt_s sets the controllers' period
    assert s.controller.mpc.input_limit_Nm == (2.0, 2.0, 2.0)
    assert s.controller.mpc.q_diag == base.mpc.q_diag  # untouched keys keep the file's values
    assert s.controller.eso == base.eso
    assert s.airframe.rigid_body.mass_kg == 3.0
    assert s.airframe.rigid_body.inertia_kg_m2 == load_airframe().rigid_body.inertia_kg_m2


def test_scenario_defaults_come_from_the_config_files_not_the_dataclasses(tmp_path: Path) -> None:
    ctrl = tmp_path / "controller.toml"
    ctrl.write_text("[mpc]\nhorizon = 7\n")
    f = tmp_path / "s.toml"
    f.write_text("duration_s = 1.0\n")
    s = load_scenario(f, controller_path=ctrl)
    assert s.controller.mpc.horizon == 7
    assert ControllerConfig().mpc.horizon != 7


CASES = [
    ("scenario-unknown-top-key", "dt_ss", "unknown key"),
    ("scenario-unknown-disturbance-key", "disturbance.amplitude", "unknown key"),
    ("scenario-reference-wrong-length", "reference_rad", "expected a list of 3"),
    ("scenario-reference-not-number", "reference_rad[1]", "expected a number"),
    ("scenario-bad-controller-name", "controllers[1]", "expected one of 'proposed'"),
    ("scenario-duplicate-controller", "controllers", "each controller once"),
    ("scenario-empty-controllers", "controllers", "at least one"),
    ("scenario-bad-units", "disturbance.units", "expected one of 'rad_s2', 'N_m'"),
    ("scenario-negative-dt", "dt_s", "expected a period"),
    ("scenario-duration-below-dt", "duration_s", "expected a duration"),
    ("scenario-float-substeps", "substeps", "expected an integer"),
    ("scenario-singular-x0", "x0", "Euler singularity"),
    ("scenario-negative-sine-freq", "disturbance.sine_freq_rad_s", "non-negative"),
    ("scenario-sample-time-in-controller", "controller.sample_time_s", "dt_s"),
    ("scenario-controller-unknown-key", "controller.mpc.horizn", "unknown key"),
    ("scenario-controller-bad-value", "controller.mpc.horizon", "expected 1..100"),
    ("scenario-airframe-bad-inertia", "airframe.rigid_body.inertia_kg_m2", "positive"),
    ("scenario-airframe-not-table", "airframe", "expected a table"),
    ("scenario-not-toml", None, "not valid TOML"),
    ("controller-unknown-table", "mcp", "unknown key"),
    ("controller-poles-count", "eso.poles", "expected 9 poles"),
    ("controller-bad-choice", "eso.measured", "expected one of"),
    ("controller-bad-ltv-terminal", "ltv_mpc.terminal", "expected one of"),
    ("controller-smc-negative-gain", "smc.gain_rad_s2", "positive"),
    ("airframe-string-mass", "rigid_body.mass_kg", "expected a number"),
    # issue 10, item 10: never a UnicodeDecodeError, never a non-finite or unbounded value
    ("card-not-utf8", None, "not UTF-8 text: byte 0xb0 at line 2, column 14"),
    ("airframe-not-utf8", None, "not UTF-8 text: byte 0xe0 at line 1"),
    ("controller-not-utf8", None, "not UTF-8 text: byte 0xff at line 2, column 15"),
    ("scenario-not-utf8", None, "not UTF-8 text: byte 0xe9 at line 1"),
    ("sitl-not-utf8", None, "not UTF-8 text: byte 0x80 at line 1, column 3"),
    ("controller-nan-tolerance", "solver.eps_abs", "expected a finite number, got nan"),
    ("scenario-infinite-dt", "dt_s", "expected a finite number, got inf"),
    ("card-duration-1e300", "roll[0].duration_s", "up to 3600, got 1e+300"),
    ("card-infinite-rate-limit", "limits.max_abs_rate_deg_s", "expected a finite number"),
    ("card-link-silence-beyond-bound", "limits.max_link_silence_s", "at most 10 s"),
    ("card-settle-beyond-bound", "settle_s", "expected 0..600 s"),
]


def test_every_bad_file_has_a_case() -> None:
    assert sorted(p.stem for p in BAD.glob("*.toml")) == sorted(c[0] for c in CASES)


@pytest.mark.parametrize(("stem", "key", "fragment"), CASES, ids=[c[0] for c in CASES])
def test_bad_config_is_refused_with_file_key_and_expectation(
    stem: str, key: str | None, fragment: str
) -> None:
    from coaxgcs.session.card import load_card
    from coaxgcs.sitl.config import load_sitl

    path = BAD / f"{stem}.toml"
    loaders: dict[str, Callable[[Path], object]] = {
        "scenario": load_scenario,
        "controller": load_controller,
        "airframe": load_airframe,
        "card": load_card,
        "sitl": load_sitl,
    }
    loader = loaders[stem.split("-")[0]]
    with pytest.raises(ConfigError) as info:
        loader(path)
    err = info.value
    assert err.path == path
    assert err.key == key
    assert fragment in err.problem
    assert str(path) in str(err)


def test_missing_scenario_file() -> None:
    with pytest.raises(ConfigError, match="file not found"):
        load_scenario(BAD / "does-not-exist.toml")


@pytest.mark.parametrize(
    ("argv", "stem"),
    [
        (["card", "show"], "card-not-utf8"),
        (["card", "show"], "card-duration-1e300"),
        (["sim"], "scenario-not-utf8"),
    ],
)
def test_a_bad_file_on_the_command_line_is_one_line_naming_it(
    argv: list[str], stem: str, capsys: pytest.CaptureFixture[str]
) -> None:
    from coaxgcs.cli import main

    path = BAD / f"{stem}.toml"
    assert main([*argv, str(path)]) == 1
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and str(path) in err
    assert "Traceback" not in err and "UnicodeDecodeError" not in err
