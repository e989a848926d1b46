"""Fixed console data for snapshot tests: a vehicle mid-card, its link, its parameters.

Built by hand so the screens render the same every time (no clock, no SITL).
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from coaxgcs.console.state import (
    CardView,
    CheckLine,
    ControllerView,
    EventLine,
    LinkView,
    ParamResult,
    ParamRow,
    ParamsView,
    RecordingView,
    Snapshot,
    StepRow,
)
from coaxgcs.console.telemetry import PlotWindow, VehicleView
from coaxgcs.session.card import load_card
from coaxgcs.session.timeline import StepSequence

REPO = Path(__file__).resolve().parents[3]
CARD = REPO / "configs" / "cards" / "short-roll-step.toml"
T0 = 1_797_000_000.0  # a fixed wall time for the event log (UTC 2026-12-12)


def _window(t_end: float = 12.0, rate_hz: float = 100.0) -> PlotWindow:
    t = np.arange(t_end - 10.0, t_end, 1.0 / rate_hz)
    ref = np.where((t > 4.0) & (t < 8.0), 8.0, 0.0)
    since = np.where(t > 8.0, t - 8.0, np.where(t > 4.0, t - 4.0, 10.0))
    level = np.where((t > 4.0) & (t < 8.0), 0.0, 8.0)  # where the last step came from
    roll = ref + (level - ref) * np.exp(-since / 0.15) * np.cos(6.0 * since)
    roll = np.where(t < 4.0, 0.1 * np.sin(3.0 * t), roll)
    p = np.gradient(roll, t)
    pwm = np.column_stack([1540 + 4 * roll, 1540 - 3 * roll, 1540 + 0 * roll])
    return PlotWindow(
        10.0,
        float(t[-1]),
        np.column_stack([t, roll]),
        np.column_stack([t, ref]),
        np.column_stack([t, p]),
        np.column_stack([t, pwm]),
    )


def flying_snapshot(link_state: str = "up") -> Snapshot:
    """A vehicle in the middle of the short roll-step card, off-board."""
    card = load_card(CARD)
    seq = StepSequence(card)
    tl = np.linspace(0, seq.end_s, 200)
    link = LinkView(
        connection="udpout:127.0.0.1:14550 (built-in SITL)",
        state=link_state,  # type: ignore[arg-type]
        vehicle=(1, 1),
        vehicle_type="COAXIAL",
        autopilot="GENERIC",
        heartbeat_age_s=0.4 if link_state == "up" else 2.3,
        rates_hz={"ATTITUDE": 99.6, "SERVO_OUTPUT_RAW": 99.6, "ATTITUDE_TARGET": 49.8},
        requested_hz={"ATTITUDE": 100.0, "SERVO_OUTPUT_RAW": 100.0, "ATTITUDE_TARGET": 50.0},
        rx_msgs_per_s=305.0,
        seq_lost=3,
        loss_percent=0.1,
        bad_crc=1,
        latency_ms=0.4,
        outages=0 if link_state == "up" else 1,
        detail="" if link_state == "up" else "link lost: reopening",
    )
    vehicle = VehicleView(
        armed=True,
        mode="OFFBOARD",
        custom_mode=2,
        vehicle_time_s=11.99,
        attitude_deg=(7.62, -0.21, 0.05),
        rates_deg_s=(3.1, -0.4, 0.0),
        pwm_us=(1570, 1517, 1540),
        target_deg=(0.0, 0.0, 0.0),
        target_rates_deg_s=(0.0, 0.0, 0.0),
        messages=12345,
    )
    controller = ControllerView(
        active=True,
        cycles=180,
        sent=179,
        stale=1,
        solve_time_ms=0.31,
        latency_ms=1.2,
        status="solved",
        d_hat_rad_s2=(2.95, -0.04, 0.01),
        x_s=(math.radians(8.0), 0.0, 0.0, 0.0, 0.0, 0.0),
        u_Nm=(0.12, -0.01, 0.0),
    )
    checks = (
        CheckLine("link_healthy", True, "heartbeat fresh, ATTITUDE 4 ms old"),
        CheckLine("message_rates", True, "ATTITUDE 99.6 Hz, SERVO_OUTPUT_RAW 99.6 Hz"),
        CheckLine("parameters_verified", True, "11 airframe parameters match"),
        CheckLine("vehicle_state", True, "disarmed, onboard, level (tilt 0.1 deg)"),
    )
    steps = (StepRow("roll[0] step", 0.5, 8.0, 0.21, 4.3, 0.42, 0.05, 1.9),)
    card_view = CardView(
        path=str(CARD),
        name=card.name,
        description=card.description,
        mode=card.mode,
        phase="running",
        run_time_s=2.4,
        end_s=seq.end_s,
        checks=checks,
        marks=("start roll[0] step", "end roll[0] step", "start roll[1] step"),
        steps=steps,
        timeline=np.column_stack([tl, np.degrees(seq.sample(tl)[:, 0])]),
        maneuvers=("  0.50-  2.00 s  roll[0] step", "  2.00-  3.50 s  roll[1] step"),
        log_path="logs/short-roll-step-20261212-120000.mcap",
    )
    rows = (
        ParamRow("AF_TLIM_R", 4.0, 9, 0.01, 100.0, "output torque limit, N m"),
        ParamRow("ARM_LEVEL_DEG", 5.0, 9, 0.5, 90.0, "pre-arm: max |roll|, |pitch|, deg"),
        ParamRow("DIST_MODE", 0.0, 6, 0.0, 4.0, "disturbance model"),
        ParamRow("FS_OFFB_TO_MS", 100.0, 6, 10.0, 5000.0, "off-board timeout, ms"),
        ParamRow("MPC_N", 20.0, 6, 2.0, 60.0, "MPC horizon, steps"),
    )
    params = ParamsView(
        received=5,
        total=5,
        rows=rows,
        results=(
            ParamResult("ARM_LEVEL_DEG", 6.0, 6.0, True, "verified"),
            ParamResult("DIST_MODE", 9.0, None, False, "refused here: out of range [0, 4]"),
        ),
        generation=1,
    )
    events = (
        EventLine(T0 + 0.0, "vehicle_found", "vehicle 1/1 type 3 autopilot 0"),
        EventLine(T0 + 2.1, "statustext", "Armed in ONBOARD_ATTITUDE"),
        EventLine(T0 + 2.2, "ack", "DO_SET_MODE: ACCEPTED"),
        EventLine(T0 + 2.7, "step_start", "start roll[0] step"),
        EventLine(T0 + 4.2, "step_end", "end roll[0] step"),
        EventLine(T0 + 4.2, "step_start", "start roll[1] step"),
        EventLine(T0 + 4.3, "statustext", "Failsafe armed: 100 ms", 4),
    )
    recording = RecordingView("logs/short-roll-step-20261212-120000.mcap", 1_234_567, 23456, 0, 3)
    return Snapshot(
        seq=1,
        link=link,
        vehicle=vehicle,
        plots=_window(),
        controller=controller,
        card=card_view,
        params=params,
        recording=recording,
        events=events,
    )


def card_files() -> list[Path]:
    """The cards shipped in configs/cards/."""
    return sorted((REPO / "configs" / "cards").glob("*.toml"))


def onboard_card(folder: Path, name: str = "tmux-roll-step") -> Path:
    """The short roll-step card (8 deg and back, 3 s), flown by the on-board controller: a card
    whose flight does not hang on this machine's load (an off-board card's ``loop_timing``
    preflight rightly refuses a machine too loaded to close the loop in time).

    Its link-silence limit is 1 s instead of the card's 0.3 s: the console tests are about
    the screens, and at load 6 a console's engine process once went 0.3 s without reading
    telemetry (the card then aborted, rightly). The vehicle's own controller flies it."""
    text = CARD.read_text().replace('mode = "offboard"', 'mode = "onboard"')
    text = text.replace("max_link_silence_s = 0.3", "max_link_silence_s = 1.0")
    assert 'mode = "onboard"' in text and "max_link_silence_s = 1.0" in text
    card = folder / f"{name}.toml"
    card.write_text(text.replace('name = "short-roll-step"', f'name = "{name}"'))
    return card


async def redrawn(pilot: Any, app: Any, times: int = 2, timeout_s: float = 10.0) -> None:
    """Wait until ``app`` has drawn ``times`` more snapshots than now and handled what that
    posted: the screens show what the keys pressed before this call asked for. An event to wait
    for, not a sleep (the feed draws at ``redraw_hz``, 20 Hz by default)."""
    want = app.redraws + times
    deadline = time.monotonic() + timeout_s  # a bound on a test gone wrong
    while app.redraws < want:
        if time.monotonic() > deadline:
            raise AssertionError(f"no redraw within {timeout_s:g} s ({app.redraws} of {want})")
        await pilot.pause(0.01)
    await pilot.pause()
