"""``coaxgcs sysid`` as a user runs it: usage errors exit 2, refusals are one line and exit 1,
and a log of known truth identifies through the whole command (figures, CSV, JSON, airframe).

The known-truth flight (marked e2e) flies the shipped identification card against the real SITL
over loopback with a plant that differs from the airframe file (inertia, servo lag, sensor
delay), then checks the issue's targets: inertia within 5 % on roll and pitch and 10 % on yaw,
lag within 20 %, delay within 5 ms.
"""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import pytest

from coaxgcs.cli import main
from coaxgcs.config import CONFIG_DIR, load_airframe
from tests.replay.mcap_fixtures import write_flight

# A mismatched plant: every axis off, in both directions, inside 0.7x-1.4x and 0-30 ms.
TRUTH_SCALE = (1.3, 0.8, 1.2)
TRUTH_LAG_S = 0.03
TRUTH_DELAY_MS = 15
NOMINAL_J = (0.0768, 0.0775, 0.0361)
INERTIA_TOL = (0.05, 0.05, 0.10)

# The shipped identification card (three 6 s chirps and a 3-2-1-1 per axis, all axes at once),
# with 2 s of link silence allowed instead of 0.5 s: at 250 Hz telemetry on a loaded 2-core
# machine the ground station's reader was measured to fall 0.51 s behind (load average 16-18),
# and a gap inside a segment only leaves that segment out of the identification. Not a shorter
# card: one 8 s chirp and a 3-2-1-1 gave the inertia a bootstrap spread of 2-3.4 % (errors up
# to 5.35 % on roll, alone on the machine), too close to the 5 % target to test it; the shipped
# card gives 1-2 % (errors within 2.4 % in four runs, 2026-12-21).
SYSID_CARD = (CONFIG_DIR / "cards" / "sysid.toml").read_text()
assert "max_link_silence_s = 0.5" in SYSID_CARD
SYSID_CARD = SYSID_CARD.replace("max_link_silence_s = 0.5", "max_link_silence_s = 2.0")


@pytest.mark.parametrize(
    "argv",
    [
        ["sysid", "x.mcap"],  # --out is required
        ["sysid", "x.mcap", "--out", "o", "--window", "5:2"],
        ["sysid", "x.mcap", "--out", "o", "--window", "nan:2"],
        ["sysid", "x.mcap", "--out", "o", "--segment", "-1"],
        ["sysid", "x.mcap", "--out", "o", "--axis", "heave"],
        ["sysid", "x.mcap", "--out", "o", "--format", "gif"],
        ["sysid", "x.mcap", "--out", "o", "--window", "1:2", "--segment", "0"],
    ],
)
def test_usage_errors_exit_2(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse's own usage errors
        code = exc.code  # type: ignore[assignment]
    assert code == 2
    assert "sysid: error:" in capsys.readouterr().err


def test_missing_log_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["sysid", str(tmp_path / "none.mcap"), "--out", str(tmp_path)]) == 1
    err = capsys.readouterr().err.strip()
    assert "none.mcap" in err and "no such file" in err and len(err.splitlines()) == 1


def test_log_of_steps_only_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    log = tmp_path / "steps.mcap"
    write_flight(log)
    assert main(["sysid", str(log), "--axis", "roll", "--out", str(tmp_path)]) == 1
    err = capsys.readouterr().err.strip()
    assert "steps.mcap: no identification segment (chirp, 3-2-1-1 or doublet) on roll" in err
    assert main(["sysid", str(log), "--out", str(tmp_path)]) == 1  # all axes: none identified
    assert "no axis identified" in capsys.readouterr().err


def test_window_without_excitation_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    log = tmp_path / "steps.mcap"
    write_flight(log)  # roll steps; pitch never moves
    argv = ["sysid", str(log), "--axis", "pitch", "--window", "1:12", "--out", str(tmp_path)]
    assert main(argv) == 1
    err = capsys.readouterr().err
    assert "pitch window 1.00-12.00 s: no excitation in the input" in err


@pytest.mark.e2e
# serial: in the parallel lane, beside another end-to-end test, the identified roll inertia came
# out 5.7 % off (bound 5 %) once, against 2.3 % at most alone; the flight is real time, and a
# loaded machine changes what it excites (see the closing note of 2026-12-20). Alone, it holds.
@pytest.mark.serial
def test_mismatched_sitl_plant_is_identified(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from coaxgcs.session.flight import fly, load_setup
    from coaxgcs.sitl.launcher import SitlProcess

    card = tmp_path / "sysid.toml"
    card.write_text(SYSID_CARD)
    sitl_cfg = tmp_path / "sitl.toml"
    sitl_cfg.write_text(
        f'airframe = "{CONFIG_DIR / "airframe.toml"}"\n'
        f"[plant]\ninertia_scale = {list(TRUTH_SCALE)}\n"
        f"actuator_time_constant_s = {TRUTH_LAG_S}\n"
        f"[sensors]\ndelay_ms = {TRUTH_DELAY_MS}\n"
        f'[controller]\nconfig = "{CONFIG_DIR / "controller.toml"}"\n'
    )
    parm = tmp_path / "sitl.parm"
    parm.write_text("FS_OFFB_TO_MS 300\n")
    log = tmp_path / "sysid.mcap"
    setup = load_setup(
        card, log_path=log, sitl=True, controller_path=CONFIG_DIR / "controller-sysid.toml"
    )
    with SitlProcess("udpin:127.0.0.1:0", config=sitl_cfg, params_file=parm) as sitl:
        result = fly(sitl.gcs_link, setup)
    assert result.outcome == "completed", result.reason

    out = tmp_path / "out"
    airframe = tmp_path / "identified.toml"
    argv = ["sysid", str(log), "--out", str(out), "--json", "--write-airframe", str(airframe)]
    assert main(argv) == 0
    doc = json.loads(capsys.readouterr().out)
    axes = {a["axis"]: a for a in doc["axes"]}
    assert set(axes) == {"roll", "pitch", "yaw"}
    for i, axis in enumerate(("roll", "pitch", "yaw")):
        est = axes[axis]["estimates"]
        truth_j = NOMINAL_J[i] * TRUTH_SCALE[i]
        assert abs(est["inertia_kg_m2"]["value"] / truth_j - 1) < INERTIA_TOL[i], (axis, est)
        assert abs(est["lag_s"]["value"] / TRUTH_LAG_S - 1) < 0.20, (axis, est)
        assert abs(est["delay_s"]["value"] - TRUTH_DELAY_MS / 1000) < 0.005, (axis, est)
        assert axes[axis]["input"] == "torque" and axes[axis]["vaf_pct"] > 80
        for suffix in ("_bode.png", "_bode.svg", "_bode.pdf", "_time.png", ".csv"):
            assert (out / f"sysid_sysid_{axis}{suffix}").stat().st_size > 0
    # the written airframe: identified inertia and lag, every other line as it was
    written = load_airframe(airframe)
    assert written.rigid_body.inertia_kg_m2 == pytest.approx(
        [axes[a]["estimates"]["inertia_kg_m2"]["value"] for a in ("roll", "pitch", "yaw")],
        rel=1e-3,
    )
    assert abs(written.actuator.time_constant_s / TRUTH_LAG_S - 1) < 0.20
    original = (CONFIG_DIR / "airframe.toml").read_text().splitlines()
    changed = [
        (a, b) for a, b in zip(original, airframe.read_text().splitlines(), strict=True) if a != b
    ]
    assert [a.split("=")[0].strip() for a, _ in changed] == ["inertia_kg_m2", "time_constant_s"]
    assert tomllib.loads(airframe.read_text())["pwm"] == tomllib.loads("\n".join(original))["pwm"]
    assert any("delay not written" in c for c in doc["airframe"]["changes"])
