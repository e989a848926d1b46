"""Parameters against the real SITL: pull, diff, push from the CLI; gain upload on a lossy link."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from coaxgcs.cli import main
from coaxgcs.config import load_airframe, load_controller
from coaxgcs.errors import ParameterError
from coaxgcs.link.protocol import LinkConfig
from coaxgcs.link.runner import LinkRunner
from coaxgcs.params import parmfile
from coaxgcs.params.client import ParamConfig
from coaxgcs.params.encoding import f32
from coaxgcs.params.gains import eso_gain, eso_gain_name, upload_gains
from coaxgcs.sitl.launcher import SitlProcess
from tests.coaxgcs.link.lossy_relay import LossyUdpRelay

pytestmark = [pytest.mark.slow, pytest.mark.e2e]


@dataclasses.dataclass
class Outcome:
    returncode: int
    stdout: str
    stderr: str


def _cli(capsys: pytest.CaptureFixture[str], *args: str) -> Outcome:
    """The real command line, in this process (no interpreter start-up per call)."""
    code = main(list(args))
    out = capsys.readouterr()
    return Outcome(code, out.out, out.err)


def test_pull_diff_push_from_the_command_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    pulled = tmp_path / "vehicle.parm"
    with SitlProcess("udpin:127.0.0.1:0", speedup=1.0) as sitl:
        link = ["--connect", sitl.gcs_link]
        out = _cli(capsys, "params", "pull", "--out", str(pulled), *link)
        assert out.returncode == 0, out.stderr
        values = parmfile.load(pulled)
        assert len(values) > 100 and values["MPC_N"] == 4.0 and "CTRL_REV" in values

        edited = tmp_path / "edited.parm"
        lines = [
            "MPC_Q1 123.25" if line == "MPC_Q1 100" else line
            for line in pulled.read_text().splitlines()
            if not line.startswith("SR_ATT_TARGET ")
        ]
        edited.write_text("\n".join(lines) + "\n# a comment line\nSR_ATT_TARGET, 10\n")
        out = _cli(capsys, "params", "diff", str(edited), *link)
        assert out.returncode == 1  # differences, as diff(1) says them
        was = parmfile.format_value(values["SR_ATT_TARGET"])
        assert out.stdout.splitlines() == ["~ MPC_Q1 100 -> 123.25", f"~ SR_ATT_TARGET {was} -> 10"]

        out = _cli(capsys, "params", "push", str(edited), *link)
        assert out.returncode == 0, out.stderr
        assert "ok   MPC_Q1 = 123.25 verified" in out.stdout
        assert "2 set and verified, " in out.stderr and ", 0 skipped, 0 failed" in out.stderr
        out = _cli(capsys, "params", "diff", str(edited), *link)
        assert out.returncode == 0 and out.stdout == ""  # the vehicle now holds the file
        assert "no differences" in out.stderr

        refused = tmp_path / "refused.parm"
        refused.write_text("MPC_N 50\nNOT_A_PARAM 1\n")
        out = _cli(capsys, "params", "push", str(refused), *link)
        assert out.returncode == 1
        (line,) = out.stderr.strip().splitlines()[-1:]
        assert line.startswith("coaxgcs params: error: 2 parameters not set")
        assert "MPC_N: refused: sent 50, vehicle reports 4" in line and "NOT_A_PARAM" in line
        assert "0 set and verified, 0 already equal, 0 skipped, 2 failed" in out.stderr
        assert "FAIL NOT_A_PARAM: not a parameter of the vehicle" in out.stdout
        assert "Traceback" not in out.stderr

        # an unknown name alone: "1 failed", exit 1, one parameter in the singular
        unknown = tmp_path / "unknown.parm"
        unknown.write_text("NOT_A_PARAM 1\nMPC_N 4\n")
        out = _cli(capsys, "params", "push", str(unknown), *link)
        assert out.returncode == 1
        assert "0 set and verified, 1 already equal, 0 skipped, 1 failed" in out.stderr
        assert out.stderr.strip().splitlines()[-1] == (
            "coaxgcs params: error: 1 parameter not set: "
            "NOT_A_PARAM: not a parameter of the vehicle"
        )

        # read-only and volatile names of an autopilot are skipped and listed, never sent
        volatile = tmp_path / "volatile.parm"
        volatile.write_text("BARO1_GND_PRESS 94502.5\nSTAT_RUNTIME 1234\nMIS_TOTAL 3\nMPC_N 4\n")
        out = _cli(capsys, "params", "push", str(volatile), "--autopilot", "ardupilot", *link)
        assert out.returncode == 0, out.stderr
        assert out.stdout.splitlines() == [
            f"skip {name}: read-only or volatile on ardupilot, never written back"
            for name in ("BARO1_GND_PRESS", "STAT_RUNTIME", "MIS_TOTAL")
        ]
        assert "0 set and verified, 1 already equal, 3 skipped, 0 failed" in out.stderr
        out = _cli(capsys, "params", "diff", str(volatile), "--autopilot", "ardupilot", *link)
        assert out.returncode == 1
        note = "(push skips it: read-only or volatile)"
        assert f"+ BARO1_GND_PRESS 94502.5 (only in volatile.parm) {note}" in out.stdout
        # without the ArduPilot profile this SITL has no such parameters: failed, exit 1
        out = _cli(capsys, "params", "push", str(volatile), *link)
        assert out.returncode == 1 and ", 0 skipped, 3 failed" in out.stderr

        out = _cli(capsys, "params", "upload-gains", *link)
        assert out.returncode == 0, out.stderr
        assert "switched to controller revision 1" in out.stdout

    bad = tmp_path / "bad.parm"
    bad.write_text("MPC_N\n")
    out = _cli(capsys, "params", "push", str(bad), "--connect", "udpin:127.0.0.1:9")
    assert out.returncode == 1 and "bad.parm: line 1: expected 'NAME VALUE'" in out.stderr


def test_gain_upload_over_a_lossy_link_verified_then_a_refusal_keeps_the_old_controller() -> None:
    controller, airframe = load_controller(), load_airframe()
    with (
        LossyUdpRelay(loss=0.2, seed=4) as relay,
        SitlProcess(f"udpout:127.0.0.1:{relay.vehicle_port}", speedup=1.0),
    ):
        runner = LinkRunner(
            f"udpout:127.0.0.1:{relay.gcs_port}",
            link_config=LinkConfig(intervals_hz={}, link_timeout_s=5.0),
            param_config=ParamConfig(timeout_s=0.3, attempts=10, list_idle_s=0.3, max_in_flight=16),
        )
        with runner:
            runner.wait_for_vehicle(15.0)
            report = upload_gains(runner, controller, airframe)
            assert report.ok, report.summary()
            assert report.previous_revision == 0 and report.revision == 1
            assert len(report.results) == len(report.planned) > 90
            assert all(r.ok for r in report.results.values())
            # the relay lost frames both ways and the client made up for them
            assert relay.dropped["to_gcs"] > 0 and relay.dropped["to_vehicle"] > 0
            assert any(r.attempts > 1 for r in report.results.values())
            # read back on the vehicle: the ESO gain placed on the ground, to float32
            gain = eso_gain(controller, airframe)
            for (r, c), want in [((0, 0), gain[0, 0]), ((6, 2), gain[6, 2]), ((8, 1), gain[8, 1])]:
                assert runner.read_param(eso_gain_name(r, c)).value == f32(want)
            assert np.max(np.abs(gain)) > 1.0  # a real, non-trivial gain went over
            assert runner.read_param("CTRL_REV").value == 1.0

            # MPC_N = 50 is beyond the vehicle's range: refused on the ground, nothing sent
            long = dataclasses.replace(
                controller,
                mpc=dataclasses.replace(controller.mpc, horizon=50, q_diag=(1.0,) * 6),
            )
            with pytest.raises(ParameterError, match=r"mpc\.horizon: expected 1\.\.30 on board"):
                upload_gains(runner, long, airframe)
            assert (
                runner.read_param("MPC_Q1").value == 100.0 and runner.read_param("MPC_N").value == 4
            )

            # a value only the vehicle's state refuses (its roll torque limit lowered to 3 N·m:
            # the ground's airframe file says 4): partial upload, no switch, rollback
            for name in ("MPC_UMAX_R", "AF_TLIM_R"):
                assert runner.set_params({name: 3.0})[name].ok
            bad = dataclasses.replace(
                controller, mpc=dataclasses.replace(controller.mpc, q_diag=(1.0,) * 6)
            )
            report = upload_gains(runner, bad, airframe)
            assert not report.ok and not report.switched
            assert [r.name for r in report.failed] == ["MPC_UMAX_R"]
            assert report.failed[0].actual == 3.0
            assert "partial upload" in report.summary() and "kept controller revision 1" in (
                report.summary()
            )
            assert runner.read_param("CTRL_REV").value == 1.0  # still the previous controller
            assert set(report.restored) == {f"MPC_Q{i}" for i in range(1, 7)}
            assert all(r.ok for r in report.restored.values())
            assert runner.read_param("MPC_Q1").value == 100.0  # staged values put back
