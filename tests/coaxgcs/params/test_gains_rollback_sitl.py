"""A failed gain upload at 40 % packet loss both ways leaves nothing staged (issue 10, item 6).

The vehicle is the real SITL behind :class:`LossyUdpRelay`. The upload is made to fail for sure
(the vehicle's own roll torque limit is lowered to 3 N·m, so it refuses ``MPC_UMAX_R = 4``, a
value the contract's ranges accept: only the vehicle's state refuses it; a value the contract
refuses is never sent) while the other values differ from the vehicle's,
so some of them are accepted by the vehicle with their replies lost: exactly the values a
roll-back that trusts only the verified replies leaves behind. The vehicle's own view is read
from its ``--params-file`` (written on every accepted change, no loss in between), and arming is
then tried on a clean link: a staged value would make the vehicle refuse it.
"""

from __future__ import annotations

import dataclasses
import queue
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pytest

from coaxgcs.cli import main
from coaxgcs.config import load_airframe, load_controller
from coaxgcs.link.protocol import LinkConfig
from coaxgcs.link.runner import LinkRunner
from coaxgcs.params import parmfile
from coaxgcs.params.client import DownloadDone, ParamConfig, ParamValue, SetDone
from coaxgcs.params.encoding import same_value
from coaxgcs.params.gains import APPLY_PARAM, gain_parameters, upload_gains
from coaxgcs.sitl.launcher import SitlProcess
from coaxgcs.wire.codec import mavlink
from coaxgcs.wire.events import ModeChanged, StatusText
from tests.coaxgcs.link.lossy_relay import LossyUdpRelay

pytestmark = [pytest.mark.slow, pytest.mark.e2e]

LOSS = 0.4


def _lower_the_vehicles_roll_limit(runner: LinkRunner) -> None:
    """AF_TLIM_R (and MPC_UMAX_R) to 3 N·m on the vehicle, applied (nothing staged): the ground's
    airframe file still says 4, so gain upload's ``MPC_UMAX_R = 4`` is refused mid-upload."""
    for name, value in (("MPC_UMAX_R", 3.0), ("AF_TLIM_R", 3.0), (APPLY_PARAM, 1.0)):
        assert runner.set_params({name: value})[name].ok, name


def _arm_answer(runner: LinkRunner, timeout_s: float = 10.0) -> str:
    """Arm on a clean link: "armed", or the vehicle's PreArm refusal."""
    events = runner.subscribe()
    try:
        runner.command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
        while True:
            _, event = events.get(timeout=timeout_s)
            if isinstance(event, ModeChanged) and event.armed:
                return "armed"
            if isinstance(event, StatusText) and event.text.startswith("PreArm"):
                return event.text
    except queue.Empty:
        return "no answer"
    finally:
        runner.unsubscribe(events)


@pytest.mark.parametrize("seed", [11, 12, 13])
def test_failed_upload_at_40_percent_loss_leaves_no_value_staged(seed: int, tmp_path: Path) -> None:
    controller, airframe = load_controller(), load_airframe()
    # Another sample time moves the whole ESO gain; MPC_UMAX_R = 4 is refused, so it fails.
    bad = dataclasses.replace(
        controller,
        sample_time_s=0.02,
        mpc=dataclasses.replace(controller.mpc, q_diag=(7.0,) * 6),
    )
    planned = gain_parameters(bad, airframe)
    store = tmp_path / "vehicle.parm"
    with (
        LossyUdpRelay(loss=0.0, seed=seed) as relay,
        SitlProcess(f"udpout:127.0.0.1:{relay.vehicle_port}", params_file=store),
    ):
        runner = LinkRunner(
            f"udpout:127.0.0.1:{relay.gcs_port}",
            link_config=LinkConfig(intervals_hz={}, link_timeout_s=5.0),
            # the CLI's retry count; shorter waits than its defaults keep the test short
            param_config=ParamConfig(timeout_s=0.25, list_idle_s=0.3, max_in_flight=16),
        )
        with runner:
            runner.wait_for_vehicle(15.0)
            _lower_the_vehicles_roll_limit(runner)
            before = {n: v.value for n, v in runner.pull_params().values.items()}
            relay.loss = LOSS
            report = upload_gains(runner, bad, airframe, restore_dir=tmp_path)
            relay.loss = 0.0
            assert not report.ok and not report.switched
            assert "MPC_UMAX_R" in [r.name for r in report.failed]
            assert relay.dropped["to_gcs"] > 0 and relay.dropped["to_vehicle"] > 0
            # the vehicle's own table (written on every accepted change): back to the snapshot
            on_vehicle = parmfile.load(store)
            staged = sorted(n for n in planned if not same_value(on_vehicle[n], before[n]))
            assert staged == [], report.summary()
            assert report.staged == {} and report.restore_file is None
            assert on_vehicle[APPLY_PARAM] == before[APPLY_PARAM] == 1.0
            assert _arm_answer(runner) == "armed"


class _BlackoutAfterUpload:
    """The runner as the upload sees it, except that the link goes dark once the upload's
    own sets are done: the roll-back then cannot confirm anything."""

    def __init__(self, runner: LinkRunner, relay: LossyUdpRelay) -> None:
        self._runner = runner
        self._relay = relay
        self.endpoint = runner.endpoint
        self.signing_key = runner.signing_key
        self._sets = 0

    def pull_params(self, timeout_s: float = 120.0, progress: object = None) -> DownloadDone:
        return self._runner.pull_params(timeout_s)

    def set_params(
        self, values: Mapping[str, float], timeout_s: float = 120.0
    ) -> dict[str, SetDone]:
        results = self._runner.set_params(values, timeout_s)
        self._sets += 1
        if self._sets == 1:
            self._relay.loss = 1.0
        return results

    def read_param(self, name: str, timeout_s: float = 30.0) -> ParamValue:
        return self._runner.read_param(name, timeout_s)

    def subscribe(self) -> queue.SimpleQueue[tuple[int, Any]]:
        return self._runner.subscribe()

    def unsubscribe(self, q: queue.SimpleQueue[tuple[int, Any]]) -> None:
        self._runner.unsubscribe(q)


def test_a_roll_back_that_cannot_finish_names_the_staged_values_and_the_restore_command(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    controller, airframe = load_controller(), load_airframe()
    bad = dataclasses.replace(
        controller, mpc=dataclasses.replace(controller.mpc, q_diag=(7.0,) * 6)
    )
    store = tmp_path / "vehicle.parm"
    with (
        LossyUdpRelay(loss=0.0) as relay,
        SitlProcess(f"udpout:127.0.0.1:{relay.vehicle_port}", params_file=store),
    ):
        runner = LinkRunner(
            f"udpout:127.0.0.1:{relay.gcs_port}",
            link_config=LinkConfig(intervals_hz={}, link_timeout_s=30.0),
            param_config=ParamConfig(timeout_s=0.3, list_idle_s=0.3, max_in_flight=16),
        )
        with runner:
            runner.wait_for_vehicle(15.0)
            _lower_the_vehicles_roll_limit(runner)
            before = {n: v.value for n, v in runner.pull_params().values.items()}
            port = _BlackoutAfterUpload(runner, relay)
            report = upload_gains(port, bad, airframe, restore_dir=tmp_path)
            relay.loss = 0.0
            assert [r.name for r in report.failed] == ["MPC_UMAX_R"]
            # every value the vehicle accepted that differs from its boot value is now staged
            planned = gain_parameters(bad, airframe)
            changed = sorted(
                n for n in planned if n != "MPC_UMAX_R" and not same_value(planned[n], before[n])
            )
            assert len(changed) > 20 and "MPC_Q1" in changed
            assert sorted(report.staged) == changed
            assert all(same_value(report.staged[n] or 0.0, planned[n]) for n in changed)
            assert report.restore_file is not None and report.restore_file.parent == tmp_path
            assert parmfile.load(report.restore_file) == {
                n: float(parmfile.format_value(before[n])) for n in changed
            }
            command = f"coaxgcs params push {report.restore_file} --connect {runner.endpoint}"
            assert report.restore_command == command
            summary = report.summary()
            assert f"{len(changed)} values still staged (arming will be refused): " in summary
            assert summary.endswith(f"restore with: {command}")
            assert _arm_answer(runner) == f"PreArm: {changed[0]} staged, set CTRL_REV to apply"
        # the one command, as printed, through the real command line
        assert main(command.split()[1:]) == 0, capsys.readouterr().err
        assert f"{len(changed)} set and verified" in capsys.readouterr().err
        on_vehicle = parmfile.load(store)
        assert [n for n in planned if not same_value(on_vehicle[n], before[n])] == []
        with LinkRunner(
            f"udpout:127.0.0.1:{relay.gcs_port}", link_config=LinkConfig(intervals_hz={})
        ) as again:
            again.wait_for_vehicle(15.0)
            assert _arm_answer(again) == "armed"


class _BlackoutBeforeSwitch(_BlackoutAfterUpload):
    """The link goes dark right before the CTRL_REV set: the switch's fate is unknown."""

    def set_params(
        self, values: Mapping[str, float], timeout_s: float = 120.0
    ) -> dict[str, SetDone]:
        if APPLY_PARAM in values:
            self._relay.loss = 1.0
        return self._runner.set_params(values, timeout_s)


def test_an_unanswered_switch_is_reported_unknown_and_nothing_is_rolled_back(
    tmp_path: Path,
) -> None:
    """Putting the old values back under a controller that may have switched would stage them
    against it: with CTRL_REV unanswered and unread, the report says the switch is unknown."""
    controller, airframe = load_controller(), load_airframe()
    with (
        LossyUdpRelay(loss=0.0) as relay,
        SitlProcess(f"udpout:127.0.0.1:{relay.vehicle_port}"),
    ):
        runner = LinkRunner(
            f"udpout:127.0.0.1:{relay.gcs_port}",
            link_config=LinkConfig(intervals_hz={}, link_timeout_s=30.0),
            param_config=ParamConfig(timeout_s=0.3, list_idle_s=0.3, max_in_flight=16),
        )
        with runner:
            runner.wait_for_vehicle(15.0)
            port = _BlackoutBeforeSwitch(runner, relay)
            report = upload_gains(port, controller, airframe, restore_dir=tmp_path)
            relay.loss = 0.0
            assert not report.failed and not report.ok and report.switch_unknown
            assert report.restored == {} and report.staged == {}  # nothing put back blindly
            assert report.summary().endswith("is unknown (no answer for CTRL_REV): read CTRL_REV "
                                             "before arming")  # fmt: skip
            assert runner.read_param(APPLY_PARAM).value == 0.0  # indeed never arrived
