"""Flight tests end to end: the real SITL over loopback UDP, the real link, recorder and solver.

Every test runs the SITL at 1x (the session's timeline and the per-step metrics are on wall
time). The SITL's off-board timeout is set to 300 ms through its parameter file: with the
default 100 ms and a 50 ms control period a single late command trips the failsafe, and on
this shared 2-core machine stalls of 40-66 ms between an ATTITUDE's send and its command were
measured. 300 ms is still well inside what PX4 (COM_OF_LOSS_T, 1 s) and ArduPilot
(GUID_TIMEOUT, 3 s) use, and the failsafe test below shows it still firing.

Tracking bounds for the Figure 9 card (fan: 3 rad/s² steady push plus 1 rad/s² std gusts at
1 Hz, seed 0), per step, and why:

- 10-90 % rise time <= 1.0 s: the paper reports settling in about 1 s; measured 0.46-0.83 s;
- overshoot <= 25 %: measured up to 14.5 % (on the 5 deg step, where a gust is largest
  relative to the step); without the fan it is under 1 %;
- |mean error over the step's last 0.5 s| <= 1.5 deg (15 % of the 10 deg steps): the ESO
  removes the steady push; what is left is the gust the observer lags behind; measured at
  most 0.71 deg. The strict 2 %/5 % settling is not asserted: the gusts keep moving roll by
  more than 5 % of a 5 deg step (replay reports that as a reason, not a number).
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from coaxgcs.config import CONFIG_DIR, from_mapping
from coaxgcs.link.runner import LinkRunner
from coaxgcs.recorder.repair import read_messages, summarize
from coaxgcs.session.card import StepCard
from coaxgcs.session.flight import FlightSetup, fly, load_setup
from coaxgcs.session.machine import SessionTiming
from coaxgcs.session.results import FlightResult
from coaxgcs.sitl.launcher import SitlProcess
from coaxgcs.sitl.modes import MODE_HOLD
from tests.coaxgcs.link.lossy_relay import LossyUdpRelay
from tests.coaxgcs.session.broken_controller import BrokenController

pytestmark = pytest.mark.slow

CARDS = CONFIG_DIR / "cards"
FIGURE9 = CARDS / "figure9.toml"
SHORT = CARDS / "short-roll-step.toml"

RISE_MAX_S = 1.0
OVERSHOOT_MAX_PCT = 25.0
END_ERROR_MAX_DEG = 1.5


def _sitl(tmp_path: Path, link: str = "udpin:127.0.0.1:0") -> SitlProcess:
    parm = tmp_path / "sitl.parm"
    # As the demo: 100 ms is two 20 Hz control periods, and a descheduled test process (the
    # session runs in it) or a stalled SITL whose telemetry comes late leaves a command late.
    parm.write_text("FS_OFFB_TO_MS 300\n")
    return SitlProcess(link, speedup=1.0, params_file=parm)


def _events(log: Path) -> list[tuple[int, dict[str, Any]]]:
    return [(t, rec) for _, t, rec in read_messages(log, "/events")]


def _kinds(log: Path) -> list[str]:
    return [rec["kind"] for _, rec in _events(log)]


def _assert_tracks(result: FlightResult) -> None:
    steps = result.steps
    assert steps, "no step results"
    for r in steps:
        rise = r.values.get("rise_time_s")
        overshoot = r.values.get("overshoot_pct")
        assert rise is not None and rise <= RISE_MAX_S, (r.label, rise, r.reasons)
        assert overshoot is not None and overshoot <= OVERSHOOT_MAX_PCT, (r.label, overshoot)
        assert abs(math.degrees(r.final_error_rad)) <= END_ERROR_MAX_DEG, r


def _assert_log(log: Path, result: FlightResult, *, offboard: bool) -> None:
    summary = summarize(log)
    assert summary.complete and summary.problem is None
    topics = summary.topics
    for topic, hz in (("/vehicle/attitude", 100), ("/vehicle/servo_output", 100)):
        assert topics[topic].rate_hz == pytest.approx(hz, rel=0.1), topic
    for topic in ("/vehicle/rates", "/vehicle/heartbeat", "/link/health", "/events",
                  "/mavlink/raw", "/params/changes", "/session/reference"):  # fmt: skip
        assert topics[topic].count > 0, topic
    if offboard:
        assert topics["/offboard/cycle"].rate_hz == pytest.approx(20.0, rel=0.1)
        cycles = [rec for _, _, rec in read_messages(log, "/offboard/cycle")]
        assert all(c["sent"] == 1 or c["reason"].startswith("stale") for c in cycles)
        # A sample already too old when the loop took it is not run ("not run", internals
        # null); the caller bounds how many stale cycles there may be.
        ran = [c for c in cycles if c["status"] != "not run"]
        assert all(c["reason"].startswith("stale") for c in cycles if c["status"] == "not run")
        assert len(ran) >= 0.97 * len(cycles)
        for key in (
            "d_hat_roll_rad_s2",
            "x_s_roll_rad",
            "expected_p_rad_s",
            "expected_pwm_roll_us",
        ):
            assert all(math.isfinite(c[key]) for c in ran), key
    # No sample lost: the vehicle's clock advances by one 10 ms period between ATTITUDEs.
    vt = np.array([rec["vehicle_time_s"] for _, _, rec in read_messages(log, "/vehicle/attitude")])
    assert np.diff(vt).max() < 0.015
    health = [rec for _, _, rec in read_messages(log, "/link/health")][-1]
    assert health["recorder_drops_total"] == 0 and health["seq_lost_total"] == 0
    # Step markers: a start and an end per maneuver, at the card's times after arming.
    events = _events(log)
    armed_ns = next(t for t, rec in events if rec["kind"] == "armed")
    starts = [(t, rec) for t, rec in events if rec["kind"] == "step_start"]
    ends = [rec for _, rec in events if rec["kind"] == "step_end"]
    assert len(starts) == len(ends) == len(result.steps)
    for (t, rec), step in zip(starts, result.steps, strict=True):
        assert (t - armed_ns) / 1e9 == pytest.approx(step.start_s, abs=1e-3)
        assert rec["axis"] == "roll" and math.isfinite(rec["target_rad"])
    assert {
        "coaxgcs.card",
        "coaxgcs.controller_config",
        "coaxgcs.recording",
        "coaxgcs.params",
    } <= set(summary.metadata)
    assert summary.metadata["coaxgcs.recording"]["sitl"] == "true"
    assert _kinds(log)[-1] == "session_end" or "session_end" in _kinds(log)


def refused_for_load(result: FlightResult) -> bool:
    """The off-board card's ``loop_timing`` preflight refused a machine too loaded to close the
    loop in time (nothing was armed or sent)."""
    return result.outcome == "preflight_failed" and any(
        name == "loop_timing" and not ok for name, ok, _ in result.checks
    )


def _fly(sitl: SitlProcess, setup: FlightSetup, **kw: Any) -> FlightResult:
    """Fly; flown again, up to three times, after a ``loop_timing`` refusal (beside another
    test at load 6 it refused with loop p99 75.7 ms): right, and not these tests' subject."""
    for _ in range(3):
        result = fly(sitl.gcs_link, setup, **kw)
        if not refused_for_load(result):
            break
    return result


def test_demo_flies_figure9_offboard_tracks_and_logs_everything(tmp_path: Path) -> None:
    from coaxgcs.commands.demo import run_demo

    for _ in range(3):  # flown again after a loop_timing refusal, as _fly does
        result, log, figures = run_demo(tmp_path / "demo")
        if not refused_for_load(result):
            break
    assert result.outcome == "completed", result.reason
    assert log == tmp_path / "demo" / "figure9.mcap"
    assert sorted(p.suffix for p in figures) == [".csv", ".pdf", ".png", ".svg"]
    assert all(p.stat().st_size > 1000 for p in figures)
    assert [name for name, ok, _ in result.checks if ok] == [
        "link_healthy",
        "message_rates",
        "vehicle_state",
        "parameters_verified",
        "loop_timing",
        "disturbance_set",
    ]
    # 20 Hz for 12 s. A command the machine stalled past one period is held back as stale
    # (correct behaviour): seen for 0-2 of 240 here; more than 3 % would be a real problem.
    c = result.counters
    assert c["cycles"] >= 230 and c["guarded"] == 0 and c["fallbacks"] == 0
    assert c["stale"] <= 0.03 * c["cycles"] and c["sent"] >= c["cycles"] - c["stale"]
    _assert_tracks(result)
    _assert_log(log, result, offboard=True)
    # replay reads the same log into Figure 9 with the same steps
    from replay.log import load
    from replay.metrics import analyze

    flight = load(log)
    assert len(analyze(flight, "roll")) == len(result.steps)


def test_figure9_onboard_completes_with_uploaded_gains(tmp_path: Path) -> None:
    log = tmp_path / "onboard.mcap"
    with _sitl(tmp_path) as sitl:
        result = _fly(sitl, load_setup(FIGURE9, mode="onboard", log_path=log, sitl=True))
    assert result.outcome == "completed", result.reason
    assert "gains_uploaded" in [name for name, ok, _ in result.checks if ok]
    _assert_tracks(result)
    _assert_log(log, result, offboard=False)
    refs = summarize(log).topics["/session/reference"]
    assert refs.rate_hz == pytest.approx(50.0, rel=0.1)  # the card's reference rate
    assert summarize(log).topics["/vehicle/attitude_target"].count > 0


def _card(**changes: Any) -> StepCard:
    base: dict[str, Any] = {
        "name": "e2e",
        "settle_s": 0.5,
        "limits": {"max_link_silence_s": 0.3, "max_abs_roll_deg": 15.0},
        "roll": [
            {"kind": "step", "angle_deg": 5.0, "duration_s": 2.0},
            {"kind": "step", "angle_deg": 0.0, "duration_s": 2.0},
        ],
    }
    base.update(changes)
    return from_mapping(StepCard, base)


def _setup(card: StepCard, log: Path) -> FlightSetup:
    s = load_setup(SHORT, log_path=log, sitl=True)
    # A vehicle that cannot answer (link cut, killed) is waited for 1 s instead of 30 s.
    timing = SessionTiming(safing_give_up_s=1.0)
    return FlightSetup(card, SHORT, s.airframe, s.controller, log, None, True, timing)


def test_limit_exceedance_aborts_into_the_safe_state(tmp_path: Path) -> None:
    # 70 rad/s² on roll: more than the 4 N·m servos can answer (52 rad/s²), roll runs away.
    card = _card(disturbance={"kind": "constant", "constant_rad_s2": [70.0, 0.0, 0.0]})
    log = tmp_path / "limit.mcap"
    with _sitl(tmp_path) as sitl:
        result = _fly(sitl, _setup(card, log))
    assert result.outcome == "aborted" and result.reason.startswith("limit:"), result.reason
    kinds = _kinds(log)
    assert kinds.index("abort") < kinds.index("disarmed")
    assert summarize(log).complete


@pytest.mark.serial  # its subject is the abort's lateness in ms (dev.py runs it alone)
def test_link_loss_mid_card_aborts_in_time_and_the_vehicle_falls_back_itself(
    tmp_path: Path,
) -> None:
    card = _card()
    log = tmp_path / "linkloss.mcap"
    with LossyUdpRelay(loss=0.0) as relay:
        sitl = _sitl(tmp_path, link=f"udpout:127.0.0.1:{relay.vehicle_port}")
        with sitl:
            cut = threading.Event()

            def on_status(line: str) -> None:
                if line.startswith("running") and not cut.is_set():
                    cut.set()
                    relay.loss = 1.0  # the cable is pulled, both ways

            result = fly(f"udpout:127.0.0.1:{relay.gcs_port}", _setup(card, log),
                         on_status=on_status)  # fmt: skip
            assert cut.is_set()
            assert result.outcome == "aborted" and "link lost" in result.reason, result.reason
            # Said truthfully: nothing was heard from the vehicle after the abort.
            assert not result.safe_confirmed
            assert result.safe_state == "vehicle state unknown: link still down after 1.0 s"
            # The abort came after the card's 0.3 s silence and within one telemetry period
            # (10 ms) plus one runner tick (5 ms) more -- the bound the fake-clock test pins
            # exactly -- plus 50 ms for the scheduler of this shared 2-core machine, where
            # threads were seen stalled that long.
            last_att = max(t for _, t, _ in read_messages(log, "/vehicle/attitude"))
            abort_t = next(t for t, rec in _events(log) if rec["kind"] == "abort")
            assert 0.3 < (abort_t - last_att) / 1e9 <= 0.3 + 0.01 + 0.005 + 0.05
            # The disarm never arrived: reconnecting shows the vehicle in HOLD on its own.
            relay.loss = 0.0
            with LinkRunner(f"udpout:127.0.0.1:{relay.gcs_port}") as link:
                beats: list[Any] = []
                link.add_listener(
                    lambda m, _ns: beats.append(m) if m.get_type() == "HEARTBEAT" else None
                )
                link.wait_for_vehicle(10.0)
                deadline = time.monotonic() + 5.0
                while not beats and time.monotonic() < deadline:
                    time.sleep(0.05)
                assert beats and beats[-1].custom_mode == MODE_HOLD
                assert beats[-1].base_mode & 128  # MAV_MODE_FLAG_SAFETY_ARMED: still flying
    assert summarize(log).complete


def test_sitl_killed_mid_card_aborts(tmp_path: Path) -> None:
    log = tmp_path / "killed.mcap"
    with _sitl(tmp_path) as sitl:

        def on_status(line: str) -> None:
            if line.startswith("running") and sitl.alive:
                sitl.kill()

        result = _fly(sitl, _setup(_card(), log), on_status=on_status)
    assert result.outcome == "aborted" and "link lost" in result.reason
    assert "abort" in _kinds(log) and summarize(log).complete


def test_injected_solver_failure_never_reaches_the_vehicle(tmp_path: Path) -> None:
    log = tmp_path / "broken.mcap"

    def factory(airframe: Any, cfg: Any) -> BrokenController:
        return BrokenController(airframe, cfg, good_steps=20, bad=np.array([np.nan, 0.0, 0.0]))

    with _sitl(tmp_path) as sitl:
        result = _fly(sitl, _setup(_card(), log), controller_factory=factory)
    # The guard held the NaN back; the vehicle stopped hearing commands and fell back by its
    # timeout, never because it received a NaN.
    assert result.outcome == "aborted" and "left offboard mode for hold" in result.reason, (
        result.outcome,
        result.reason,
    )
    assert result.counters["guarded"] >= 1
    texts = [rec["text"] for _, rec in _events(log) if rec["kind"] == "statustext"]
    assert any("no offboard command" in t for t in texts)
    assert not any("NaN or out of range" in t for t in texts)
    cycles = [rec for _, _, rec in read_messages(log, "/offboard/cycle")]
    # Every NaN the controller gave was held back by the guard; a cycle may also go unsent
    # because its sample was stale (a loaded machine), never for another reason.
    ran = [r for r in cycles if r["status"] != "not run"]  # skipped as stale: not run
    nan_out = [r for r in ran if r["u_roll_Nm"] is None or not math.isfinite(r["u_roll_Nm"])]
    assert nan_out and all(r["sent"] == 0 and r["reason"].startswith("guard") for r in nan_out)
    unsent = [r for r in cycles if r["sent"] == 0]
    assert all(r["reason"].startswith(("guard", "stale")) for r in unsent), unsent
    # The 20 good steps ran; each was sent, or was ready too late for its sample (stale).
    good = [r for r in ran if r["u_roll_Nm"] is not None and math.isfinite(r["u_roll_Nm"])]
    assert len(good) == 20
    assert all(r["sent"] == 1 or r["reason"].startswith("stale") for r in good), good
    assert result.counters["sent"] == sum(r["sent"] for r in good) >= 1


#: Execs ``coaxgcs`` with SIGINT ignored, as a non-interactive shell starts a background job
#: (``coaxgcs fly ... &`` in a script); an ignored signal stays ignored across exec.
SIGINT_IGNORED = (
    "import os, signal, sys; signal.signal(signal.SIGINT, signal.SIG_IGN); "
    "os.execv(sys.executable, [sys.executable, '-m', 'coaxgcs.cli', *sys.argv[1:]])"
)


# Serial: the test signals a `coaxgcs fly` once its card runs, so a loop_timing refusal (beside
# another test at load 6: loop p99 75.7 ms against the 50 ms stale limit) leaves nothing to
# signal; the in-process flights fly again after such a refusal instead (_fly).
@pytest.mark.serial
@pytest.mark.parametrize(
    "sig", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP], ids=["SIGINT", "SIGTERM", "SIGHUP"]
)
def test_a_stop_signal_mid_card_leaves_the_vehicle_safe_and_the_log_valid(
    tmp_path: Path, sig: signal.Signals
) -> None:
    """``kill -INT``, ``kill`` and a closed terminal (SIGHUP) mid-card abort into the safe
    state, even for a ``fly`` that inherited SIGINT ignored (it flew its card to the end
    before; SIGHUP killed it, the vehicle armed)."""
    log = tmp_path / "stopped.mcap"
    with _sitl(tmp_path) as sitl:
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        proc = subprocess.Popen(
            [sys.executable, "-c", SIGINT_IGNORED, "fly", "--connect", sitl.gcs_link,
             "--card", str(SHORT), "--log", str(log)],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
        )  # fmt: skip
        assert proc.stderr is not None
        for line in proc.stderr:
            if line.startswith(("settling", "running")):
                proc.send_signal(sig)
                break
        out, err = proc.communicate(timeout=30)
    assert proc.returncode == 1, err
    assert f"aborted: operator abort ({sig.name})" in out
    kinds = _kinds(log)
    assert kinds.index("abort") < kinds.index("disarmed")
    # The vehicle said so itself (its heartbeat is 1 Hz, the ACK and STATUSTEXT come at once).
    texts = [rec["text"] for _, rec in _events(log) if rec["kind"] == "statustext"]
    assert texts[-1] == "Disarmed"
    assert summarize(log).complete


def test_preflight_refuses_a_vehicle_whose_airframe_differs_and_never_arms(
    tmp_path: Path,
) -> None:
    log = tmp_path / "preflight.mcap"
    parm = tmp_path / "sitl.parm"
    parm.write_text("FS_OFFB_TO_MS 300\nAF_TLIM_R 3.0\n")  # the commands would mean 3/4 the torque
    with SitlProcess("udpin:127.0.0.1:0", speedup=1.0, params_file=parm) as sitl:
        result = _fly(sitl, _setup(_card(), log))
    assert result.outcome == "preflight_failed"
    assert "parameters_verified failed" in result.reason
    assert "AF_TLIM_R is 3, ground station assumes 4" in result.reason
    kinds = _kinds(log)
    assert "armed" not in kinds and "arming" not in kinds
    texts = [rec["text"] for _, rec in _events(log) if rec["kind"] == "statustext"]
    assert not any(t.startswith("Armed") for t in texts)


def _arm_from_another_client(sitl: SitlProcess) -> None:
    """Arm the SITL (forced, as another ground station might) and wait for its heartbeat to
    say armed, judged by the vehicle's own messages."""
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(sitl.gcs_link, source_system=200)
    try:
        for _ in range(10):  # udpout: the vehicle answers once it has heard from us
            conn.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, 0, 0, 0, 0)
            if conn.wait_heartbeat(timeout=1) is not None:
                break
        else:
            raise AssertionError("no heartbeat from the SITL")
        armed_flag = mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        for _ in range(20):
            conn.mav.command_long_send(
                conn.target_system, conn.target_component,
                mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 21196, 0, 0, 0, 0, 0,
            )  # fmt: skip
            hb = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=2)
            if hb is not None and hb.base_mode & armed_flag:
                return
        raise AssertionError("the SITL did not report armed")
    finally:
        conn.close()


@pytest.mark.e2e
@pytest.mark.parametrize("mode", ["onboard", "offboard"])
def test_an_armed_vehicle_is_refused_before_any_parameter_is_sent(
    tmp_path: Path, mode: str
) -> None:
    # Issue 10 item 7c: gain upload and disturbance set-up write parameters; an armed vehicle
    # is refused by vehicle_state before either runs. Counted on the wire: every frame the
    # ground station wrote is in the log's raw channel.
    log = tmp_path / "armed.mcap"
    card = _card(mode=mode, disturbance={"kind": "fan"})
    with _sitl(tmp_path) as sitl:
        _arm_from_another_client(sitl)
        result = _fly(sitl, _setup(card, log))
    assert result.outcome == "preflight_failed"
    assert "vehicle_state failed: vehicle already armed" in result.reason
    param_set_id = 23  # MAVLink PARAM_SET
    tx = [rec for _, _, rec in read_messages(log, "/mavlink/raw") if rec["direction"] == "tx"]
    assert tx, "the log's raw channel holds the frames sent"
    assert [r for r in tx if r["msg_id"] == param_set_id] == []
    names = [name for name, _, _ in result.checks]
    assert "gains_uploaded" not in names and "disturbance_set" not in names
