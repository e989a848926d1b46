"""Faults of a flight-test day against the real SITL over loopback UDP (issue 10, items 3-5).

- the link black-holed mid-card: the vehicle ends in HOLD and disarmed, confirmed by itself;
- the ``fly`` process stopped (SIGSTOP) mid-card: no command computed from an over-age sample
  reaches the vehicle, and the stale counter says what was skipped;
- another client cuts the ATTITUDE rate mid-card: the loop notices, re-requests, and recovers
  or aborts to HOLD, never diverges.

Timing is judged on the vehicle's clock (``time_boot_ms``) and by events, not by sleeps.
"""

from __future__ import annotations

import math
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
from coaxgcs.sitl.launcher import SitlProcess
from coaxgcs.sitl.modes import MODE_HOLD
from tests.coaxgcs.link.lossy_relay import LossyUdpRelay

# serial: a stopped process's stale commands and the detection times are the machine's own
# lateness, which a test running beside it would add to (dev.py runs these alone).
pytestmark = [pytest.mark.slow, pytest.mark.e2e, pytest.mark.serial]

SHORT = CONFIG_DIR / "cards" / "short-roll-step.toml"


def _sitl(tmp_path: Path, link: str) -> SitlProcess:
    parm = tmp_path / "sitl.parm"
    parm.write_text("FS_OFFB_TO_MS 300\n")  # as test_flight_sitl: a loaded 2-core machine
    return SitlProcess(link, speedup=1.0, params_file=parm)


def _card() -> StepCard:
    return from_mapping(
        StepCard,
        {
            "name": "faults",
            "settle_s": 0.5,
            "limits": {"max_link_silence_s": 0.3, "max_abs_roll_deg": 15.0},
            "roll": [
                {"kind": "step", "angle_deg": 5.0, "duration_s": 2.0},
                {"kind": "step", "angle_deg": 0.0, "duration_s": 2.0},
            ],
        },
    )


def _setup(log: Path) -> FlightSetup:
    s = load_setup(SHORT, log_path=log, sitl=True)
    return FlightSetup(_card(), SHORT, s.airframe, s.controller, log, None, True)


def _events(log: Path) -> list[tuple[int, dict[str, Any]]]:
    return [(t, rec) for _, t, rec in read_messages(log, "/events")]


def _vehicle_heartbeat(port: int) -> Any:
    """The vehicle's own next heartbeat, heard through the relay by a fresh client."""
    with LinkRunner(f"udpout:127.0.0.1:{port}") as link:
        beats: list[Any] = []
        link.add_listener(lambda m, _ns: beats.append(m) if m.get_type() == "HEARTBEAT" else None)
        link.wait_for_vehicle(10.0)
        deadline = time.monotonic() + 5.0
        while not beats and time.monotonic() < deadline:
            time.sleep(0.05)
        assert beats, "no heartbeat from the vehicle"
        return beats[-1]


def _fly_through_outage(relay: LossyUdpRelay, log: Path, outage_s: float) -> tuple[float, ...]:
    """One card with the link black-holed for ``outage_s`` once running; the fault figures:
    detection (last ATTITUDE to abort), abort to confirmed safe, regain to confirmed safe."""
    cut = threading.Event()
    back: list[float] = []

    def restore() -> None:
        relay.loss = 0.0
        back.append(time.time())

    def on_status(line: str) -> None:
        if line.startswith("running") and not cut.is_set():
            cut.set()
            relay.loss = 1.0  # both ways, for outage_s
            threading.Timer(outage_s, restore).start()

    result = fly(f"udpout:127.0.0.1:{relay.gcs_port}", _setup(log), on_status=on_status)
    assert cut.is_set() and back, "the outage never happened"
    assert result.outcome == "aborted" and "link lost" in result.reason, result.reason
    assert result.safe_confirmed, result.safe_state
    assert result.safe_state.startswith("vehicle confirmed HOLD + disarmed at +")
    # The vehicle says so itself, to a client that was not part of the flight.
    beat = _vehicle_heartbeat(relay.gcs_port)
    assert beat.custom_mode == MODE_HOLD and not beat.base_mode & 128
    assert summarize(log).complete
    events = _events(log)
    abort_t = next(t for t, rec in events if rec["kind"] == "abort")
    done_t = next(t for t, rec in events if rec["kind"] == "disarmed")
    last_att = max(t for _, t, _ in read_messages(log, "/vehicle/attitude") if t < abort_t)
    return (abort_t - last_att) / 1e9, (done_t - abort_t) / 1e9, done_t / 1e9 - back[0]


@pytest.mark.parametrize("outage_s", [1.0, 2.0])
def test_link_blackholed_mid_card_ends_confirmed_hold_and_disarmed(
    tmp_path: Path, outage_s: float
) -> None:
    link = "udpout:127.0.0.1:{}"
    with LossyUdpRelay(loss=0.0) as relay, _sitl(tmp_path, link.format(relay.vehicle_port)):
        figures = [_fly_through_outage(relay, tmp_path / f"bh{k}.mcap", outage_s) for k in range(3)]
    for detect, safe, after_back in figures:
        print(
            f"outage {outage_s:g} s: detected {detect:.2f} s after the last ATTITUDE, "
            f"confirmed safe {safe:.2f} s after the abort, {after_back:.2f} s after regain"
        )
        assert detect > 0.3 and after_back >= 0.0


class VehicleSideClock:
    """What reaches the vehicle and when, judged at the relay next to it on the vehicle's clock.

    The vehicle's time at the relay is ``relay time - min(relay time - ATTITUDE time_boot_ms)``
    (the SITL's clock follows the wall clock); a SET_ACTUATOR_CONTROL_TARGET's ``time_usec`` is
    the sample it was computed from, so its age at arrival is that time now minus its stamp.
    """

    def __init__(self) -> None:
        from coaxgcs.wire.codec import mavlink

        self._parsers = {way: mavlink.MAVLink(None) for way in ("from_vehicle", "from_gcs")}
        for p in self._parsers.values():
            p.robust_parsing = True
        self._offset_s = float("inf")
        #: (relay time, age on the vehicle clock, the sample's vehicle time) per command
        self.commands: list[tuple[float, float, float]] = []
        #: (relay time, ATTITUDE time_boot_ms in s) per ATTITUDE: the relay hop's own delay
        self.attitudes: list[tuple[float, float]] = []

    def __call__(self, way: str, data: bytes, t: float) -> None:
        for msg in self._parsers[way].parse_buffer(data) or []:
            kind = msg.get_type()
            if kind == "ATTITUDE":
                self._offset_s = min(self._offset_s, t - msg.time_boot_ms / 1000.0)
                self.attitudes.append((t, msg.time_boot_ms / 1000.0))
            elif kind == "SET_ACTUATOR_CONTROL_TARGET":
                stamp = msg.time_usec / 1e6
                self.commands.append((t, (t - self._offset_s) - stamp, stamp))

    def relay_delay_s(self, t: float, window_s: float = 0.005) -> float:
        """How late the relay thread itself was around relay time ``t``, on the vehicle clock.

        Each ATTITUDE read within ``window_s`` of ``t`` shows the relay's lateness plus the
        SITL's own sending lateness (never negative), so the *smallest* of those delays bounds
        the relay's share from above and is subtracted; taking the largest would also excuse
        the SITL's lateness and loosen the check. 0 when none was read then."""
        late = [(a - self._offset_s) - boot for a, boot in self.attitudes if abs(a - t) <= window_s]
        return max(0.0, min(late, default=0.0))


def _fly_process(relay: LossyUdpRelay, log: Path, stall_s: float) -> tuple[str, float, float]:
    """``coaxgcs fly`` as a real process, stopped (SIGSTOP) for ``stall_s`` once running.
    Returns its stdout and the relay times of the stop and the continue."""
    import os
    import signal
    import subprocess
    import sys

    env = dict(os.environ, PYTHONUNBUFFERED="1")
    card = log.with_suffix(".toml")
    card.write_text(STALL_CARD)
    proc = subprocess.Popen(
        [sys.executable, "-m", "coaxgcs.cli", "fly", "--connect",
         f"udpout:127.0.0.1:{relay.gcs_port}", "--card", str(card), "--log", str(log)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
    )  # fmt: skip
    assert proc.stderr is not None
    stopped = resumed = float("nan")
    running = 0
    for line in proc.stderr:
        # The second "running" status line (1 s apart): the step has settled, the command held
        # through the stall is small (at the step's start it would throw the vehicle over),
        # though not always small enough for the vehicle's 1 s timeout to keep it in the limits.
        running += line.startswith("running")
        if running == 2:
            os.kill(proc.pid, signal.SIGSTOP)
            stopped = time.monotonic()
            time.sleep(stall_s)  # the fault itself; nothing is judged by this sleep
            resumed = time.monotonic()
            os.kill(proc.pid, signal.SIGCONT)
            break
    out, err = proc.communicate(timeout=60)
    assert math.isfinite(resumed), f"the card never ran: {out} {err}"
    return out, stopped, resumed


#: One roll step and back; 1 s of telemetry silence allowed, so a 0.4 s stall is survivable.
#: The stall comes about 1 s into the 3 s step; the 1 s back to level is enough to show the
#: commands after it.
STALL_CARD = """
name = "stall"
mode = "offboard"
settle_s = 0.5
[limits]
max_link_silence_s = 1.0
max_abs_roll_deg = 20.0
[[roll]]
kind = "step"
angle_deg = 5.0
duration_s = 3.0
[[roll]]
kind = "step"
angle_deg = 0.0
duration_s = 1.0
"""


@pytest.mark.parametrize("stall_s", [0.4, 2.0])
def test_a_stopped_ground_station_never_sends_a_command_from_an_old_sample(
    tmp_path: Path, stall_s: float
) -> None:
    import re

    seen = VehicleSideClock()
    parm = tmp_path / "sitl.parm"
    parm.write_text("FS_OFFB_TO_MS 1000\n")  # the vehicle waits out a 0.4 s stall
    limit_s = 0.05  # the loop's stale limit: one 20 Hz control period
    with (
        LossyUdpRelay(loss=0.0, on_datagram=seen) as relay,
        SitlProcess(f"udpout:127.0.0.1:{relay.vehicle_port}", speedup=1.0, params_file=parm),
    ):
        for run in range(3):
            log = tmp_path / f"stall{run}.mcap"
            seen.commands.clear()
            seen.attitudes.clear()
            out, _stopped, resumed = _fly_process(relay, log, stall_s)
            # The SITL does not report a command's age on arrival, so it is judged at the relay
            # next to it: each age less the relay thread's own delay at that moment, measured
            # on the vehicle clock from the ATTITUDEs it read then (VehicleSideClock).
            ages = [age - seen.relay_delay_s(t) for t, age, _ in seen.commands]
            after = [(t, stamp) for t, _, stamp in seen.commands if t > resumed]
            assert ages, out
            # Checked where the vehicle is: no command from an over-age sample arrived
            # (the limit plus 20 ms for the ground station's send and the loopback hop).
            assert max(ages) <= limit_s + 0.02, (run, max(ages), out)
            if stall_s > 1.0:  # past the card's silence limit and the vehicle's timeout
                # The vehicle fell back by its own timeout during the stall ...
                texts = [rec["text"] for _, rec in _events(log) if rec["kind"] == "statustext"]
                assert any("no offboard command" in t for t in texts), (texts, out)
                # ... and the card aborted: on the silence, on the vehicle's HOLD, or on a limit
                # the vehicle broke while it held the last command for that timeout (seen once:
                # "limit: |roll| 20.6 deg > 20 deg", read from the samples waiting at SIGCONT).
                reasons = ("link lost", "for hold", "limit: ")
                assert "aborted: " in out and any(r in out for r in reasons), out
                assert "safe state: vehicle confirmed HOLD + disarmed" in out
            else:
                assert after, out
            # No burst after the stall: one command per control instant (on the fixed grid,
            # 20 ms or more apart on the vehicle's clock), and at most one computed from the
            # samples that were already waiting when the process resumed (those that had
            # passed the relay on their way to the ground station before SIGCONT): the
            # backlog is drained to its newest sample, never replayed. Judged on the
            # vehicle's sample times, not on how close together commands arrive: under load
            # the SITL's next sample can follow the first command within a few ms.
            stamps = np.array([stamp for _, stamp in after])
            assert (np.diff(stamps) >= 0.02).all(), (run, np.diff(stamps)[:6].tolist())
            waiting = [boot for t, boot in seen.attitudes if t <= resumed]
            if after and waiting:
                from_backlog = [s for s in stamps if s <= max(waiting) + 1e-6]
                assert len(from_backlog) <= 1, (run, from_backlog, max(waiting))
            # The stale counter says what was skipped, and it is what the log shows.
            stale = int(re.search(r"stale (\d+)", out).group(1))  # type: ignore[union-attr]
            cycles = [rec for _, _, rec in read_messages(log, "/offboard/cycle")]
            skipped = [c for c in cycles if not c["sent"] and c["reason"].startswith("stale")]
            assert stale == len(skipped), (stale, len(skipped))
            assert stall_s > 1.0 or stale >= (stall_s - 0.2) / 0.05, stale  # instants skipped
            old = [re.search(r"sample (\d+) ms old", c["reason"]) for c in skipped]
            assert all(int(m.group(1)) >= 1000 * limit_s for m in old if m is not None)
            print(f"stall {stall_s:g} s run {run}: {len(seen.commands)} commands reached the "
                  f"vehicle, oldest sample {1000 * max(ages):.1f} ms at arrival, stale {stale}, "
                  f"{len(after)} after SIGCONT")  # fmt: skip


def _other_client_sets_attitude_rate(relay: LossyUdpRelay, hz: float) -> None:
    """Another ground station (254/190) asks the vehicle for ATTITUDE at ``hz``."""
    from coaxgcs.wire.codec import mavlink

    msg = mavlink.MAVLink_command_long_message(
        1, 1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
        float(mavlink.MAVLINK_MSG_ID_ATTITUDE), 1e6 / hz, 0, 0, 0, 0, 0,
    )  # fmt: skip
    relay.inject_to_vehicle(msg.pack(mavlink.MAVLink(None, 254, 190)))


def test_another_client_cutting_the_attitude_rate_mid_card_is_caught(tmp_path: Path) -> None:
    log = tmp_path / "rate.mcap"
    cut: list[int] = []
    link = "udpout:127.0.0.1:{}"
    with LossyUdpRelay(loss=0.0) as relay, _sitl(tmp_path, link.format(relay.vehicle_port)):

        def on_status(line: str) -> None:
            if line.startswith("running") and not cut:
                cut.append(time.time_ns())
                _other_client_sets_attitude_rate(relay, 10.0)

        result = fly(link.format(relay.gcs_port), _setup(log), on_status=on_status)
    assert cut
    events = _events(log)
    kinds = [rec["kind"] for _, rec in events]
    assert "rate_shortfall" in kinds, kinds
    short_t = next(t for t, rec in events if rec["kind"] == "rate_shortfall")
    # Recovered (asked again, the vehicle obliged) or aborted to a confirmed HOLD (the rate
    # guard, or a card limit on this loaded machine); never diverged (the old loop reached
    # 322-470 deg/s of roll rate).
    assert result.outcome in ("completed", "aborted"), result.reason
    assert result.safe_confirmed, result.safe_state
    att = [(t, rec) for _, t, rec in read_messages(log, "/vehicle/attitude") if t > cut[0]]
    rates = [rec for _, t, rec in read_messages(log, "/vehicle/rates") if t > cut[0]]
    worst = max(max(abs(rec[k]) for k in ("p_rad_s", "q_rad_s")) for rec in rates)
    assert np.degrees(worst) < 100.0, np.degrees(worst)
    if result.outcome == "completed":
        assert "rate_recovered" in kinds
        # 100 Hz again on the vehicle's clock after the recovery.
        back = next(t for t, rec in events if rec["kind"] == "rate_recovered")
        vt = np.array([rec["vehicle_time_s"] for t, rec in att if t > back])
        assert np.median(np.diff(vt)) == pytest.approx(0.01, abs=1e-3)
    print(f"rate cut: shortfall noticed {(short_t - cut[0]) / 1e9:.2f} s after the request, "
          f"outcome {result.outcome}, max |rate| {np.degrees(worst):.0f} deg/s")  # fmt: skip


def test_the_link_asks_again_for_a_rate_another_client_changed(tmp_path: Path) -> None:
    from coaxgcs.link.protocol import LinkConfig
    from coaxgcs.wire.events import IntervalRequestResult, RateShortfall

    link = "udpout:127.0.0.1:{}"
    with LossyUdpRelay(loss=0.0) as relay, _sitl(tmp_path, link.format(relay.vehicle_port)):
        cfg = LinkConfig(intervals_hz={"ATTITUDE": 100.0, "SERVO_OUTPUT_RAW": 100.0})
        with LinkRunner(link.format(relay.gcs_port), link_config=cfg) as runner:
            events = runner.subscribe()
            runner.wait_for_vehicle(10.0)
            deadline = time.monotonic() + 20.0
            # the periodic snapshot, not the live flag: its rates go with its own flag
            while not runner.health().rates_measured and time.monotonic() < deadline:
                time.sleep(0.05)
            assert runner.health().rates_hz["ATTITUDE"] == pytest.approx(100.0, rel=0.1)
            _other_client_sets_attitude_rate(relay, 4.0)  # what MAVProxy does every 15 s
            seen: list[Any] = []
            while time.monotonic() < deadline:
                try:
                    _, ev = events.get(timeout=0.5)
                except Exception:
                    continue
                seen.append(ev)
                if isinstance(ev, IntervalRequestResult) and any(
                    isinstance(e, RateShortfall) for e in seen
                ):
                    break
            short = [e for e in seen if isinstance(e, RateShortfall)]
            assert short and short[0].message == "ATTITUDE", seen
            after = seen[seen.index(short[0]) :]
            asked = [e for e in after if isinstance(e, IntervalRequestResult)]
            assert asked and asked[-1].message == "ATTITUDE" and asked[-1].accepted, seen
            assert asked[-1].rate_hz == 100.0
