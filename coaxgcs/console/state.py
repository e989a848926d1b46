"""The immutable snapshots the engine hands the UI: everything a screen renders, nothing live.

Widgets render one :class:`Snapshot`; they never reach into the link, the recorder or the
session. Tests build snapshots by hand (see ``tests/coaxgcs/ui/fixtures.py``) to draw the
screens with fixed data.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from coaxgcs.console.telemetry import FloatArray, PlotWindow, VehicleView

LinkState = Literal["starting", "connecting", "up", "lost"]


@dataclass(frozen=True)
class LinkView:
    """The link as the console shows it."""

    connection: str = "-"
    state: LinkState = "starting"
    vehicle: tuple[int, int] | None = None
    vehicle_type: str = "-"
    autopilot: str = "-"
    heartbeat_age_s: float | None = None
    rates_hz: dict[str, float] = field(default_factory=dict)
    requested_hz: dict[str, float] = field(default_factory=dict)
    rx_msgs_per_s: float = 0.0
    seq_lost: int = 0
    loss_percent: float = 0.0
    bad_crc: int = 0
    bad_signature: int = 0
    latency_ms: float | None = None
    signing: str = "off"
    reconnects: int = 0
    outages: int = 0
    detail: str = ""


@dataclass(frozen=True)
class ControllerView:
    """The off-board loop (only while an off-board card runs)."""

    active: bool = False
    cycles: int = 0
    sent: int = 0
    stale: int = 0
    fallbacks: int = 0
    guarded: int = 0
    solve_time_ms: float | None = None
    latency_ms: float | None = None
    status: str = "-"
    ok: bool = True
    d_hat_rad_s2: tuple[float, float, float] | None = None
    x_s: tuple[float, ...] | None = None  # artificial steady state (6,)
    u_Nm: tuple[float, float, float] | None = None


@dataclass(frozen=True)
class CheckLine:
    """One preflight check: ``ok`` None while it has not run."""

    name: str
    ok: bool | None
    detail: str = ""


@dataclass(frozen=True)
class StepRow:
    """A finished step maneuver's numbers (None: could not be computed, see ``note``)."""

    label: str
    start_s: float
    size_deg: float
    rise_time_s: float | None
    overshoot_pct: float | None
    settling_5pct_s: float | None
    steady_state_error_deg: float | None
    rms_error_deg: float | None
    note: str = ""


def _no_rows() -> FloatArray:
    return np.zeros((0, 2))


@dataclass(frozen=True)
class Figure9Panels:
    """Figure 9 of one log: (a) angle and reference, (b) rate and expected rate, (c) PWM and
    expected PWM; each array is rows ``(t_s, value)`` on the log's time axis, angles in deg."""

    axis: str = "roll"
    time_axis: str = "card time"
    angle_deg: FloatArray = field(default_factory=_no_rows)
    reference_deg: FloatArray = field(default_factory=_no_rows)
    reference_name: str = "reference"
    rate_deg_s: FloatArray = field(default_factory=_no_rows)
    expected_rate_deg_s: FloatArray = field(default_factory=_no_rows)
    expected_rate_name: str = "expected rate"
    pwm_us: FloatArray = field(default_factory=_no_rows)
    expected_pwm_us: FloatArray = field(default_factory=_no_rows)
    step_starts_s: tuple[float, ...] = ()
    #: Card aborts the log records: (time, reason).
    aborts: tuple[tuple[float, str], ...] = ()
    t0_s: float = 0.0
    t1_s: float = 1.0

    @property
    def aborted(self) -> bool:
        """The log records an abort."""
        return bool(self.aborts)


@dataclass(frozen=True)
class CardView:
    """The chosen card, its timeline and the state of its run."""

    path: str = ""
    name: str = ""
    description: str = ""
    mode: str = ""
    phase: str = "idle"
    run_time_s: float | None = None
    end_s: float = 0.0
    checks: tuple[CheckLine, ...] = ()
    marks: tuple[str, ...] = ()  # step starts and ends so far, newest last
    steps: tuple[StepRow, ...] = ()
    outcome: str | None = None
    reason: str = ""
    timeline: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))  # (t, roll_deg)
    maneuvers: tuple[str, ...] = ()
    log_path: str = ""
    figure_paths: tuple[str, ...] = ()
    step_table: str = ""
    #: The card's abort limits in one line, saying which are the defaults ("" : not known).
    limits: str = ""
    #: Rows (card time s, roll deg) of the attitude samples so far (thinned), while the card
    #: runs and after.
    response_deg: FloatArray = field(default_factory=_no_rows)
    #: The flown card's Figure 9 as replay computes it, once the card has ended.
    figure9: Figure9Panels | None = None
    #: Why there is no Figure 9 after the end ("" : there is one, or the card is not over).
    figure9_error: str = ""

    @property
    def running(self) -> bool:
        """Between the start and the end of a session."""
        return self.phase not in ("idle", "done")

    @property
    def progress(self) -> float:
        """Share of the card flown, 0..1."""
        if self.run_time_s is None or self.end_s <= 0:
            return 1.0 if self.phase == "done" and self.outcome == "completed" else 0.0
        return max(0.0, min(1.0, self.run_time_s / self.end_s))


@dataclass(frozen=True)
class ParamRow:
    """A vehicle parameter and what the console knows of its range."""

    name: str
    value: float
    param_type: int
    lo: float = -math.inf
    hi: float = math.inf
    doc: str = ""


@dataclass(frozen=True)
class ParamResult:
    """The outcome of one parameter upload (local refusal or the vehicle's read-back)."""

    name: str
    requested: float
    actual: float | None
    ok: bool
    reason: str


@dataclass(frozen=True)
class ParamsView:
    """The parameter table and the last upload's results."""

    received: int = 0
    total: int = 0
    downloading: bool = False
    rows: tuple[ParamRow, ...] = ()
    results: tuple[ParamResult, ...] = ()
    generation: int = 0  # changes whenever rows change (widgets skip identical redraws)


@dataclass(frozen=True)
class RecordingView:
    """The MCAP log being written."""

    path: str = ""
    size_bytes: int = 0
    written: int = 0
    dropped: int = 0
    queued: int = 0


@dataclass(frozen=True)
class EventLine:
    """One line of the event log: STATUSTEXT, acks, marks, aborts, link changes."""

    unix_s: float
    kind: str
    text: str
    severity: int = 6


@dataclass(frozen=True)
class SafingView:
    """The console's safing outside a card (abort, quit or a lost link while armed)."""

    active: bool = False  # still re-sending HOLD / DISARM
    summary: str = ""  # what the vehicle confirmed, or what is not known ("" : never safed)
    confirmed: bool = False


@dataclass(frozen=True)
class StartupView:
    """How far the engine's start has come: ``step`` indexes the source's
    ``startup_steps()``; ``done`` once the link is open (the vehicle may not be heard yet)."""

    done: bool = True
    step: int = 0
    error: str = ""  # why the start failed ("" : it did not)


SimulatorState = Literal["none", "starting", "running", "exited", "restarting"]


@dataclass(frozen=True)
class SimulatorView:
    """The built-in SITL the console started ("none" with ``--connect``)."""

    state: SimulatorState = "none"
    pid: int | None = None
    #: How it ended, e.g. "killed by signal 9 (SIGKILL)" or "exit status 1" ("" : running).
    exit_status: str = ""
    stderr_tail: tuple[str, ...] = ()  # its last stderr lines when it ended
    restarts: int = 0

    @property
    def exited(self) -> bool:
        """The simulator ended without the console asking it to."""
        return self.state == "exited"


@dataclass(frozen=True)
class Snapshot:
    """Everything the console shows, at one instant."""

    seq: int = 0
    link: LinkView = field(default_factory=LinkView)
    vehicle: VehicleView = field(default_factory=VehicleView)
    plots: PlotWindow | None = None
    controller: ControllerView = field(default_factory=ControllerView)
    card: CardView = field(default_factory=CardView)
    params: ParamsView = field(default_factory=ParamsView)
    recording: RecordingView = field(default_factory=RecordingView)
    events: tuple[EventLine, ...] = ()
    busy: str = ""  # what a long operation is doing now ("" when idle)
    safing: SafingView = field(default_factory=SafingView)
    startup: StartupView = field(default_factory=StartupView)
    simulator: SimulatorView = field(default_factory=SimulatorView)

    @property
    def vehicle_stale(self) -> bool:
        """The vehicle values are the last ones heard, not current: the link is down (lost,
        or never up, or the simulator behind it has exited)."""
        heard = self.vehicle.messages > 0 or self.vehicle.attitude_deg is not None
        return heard and (self.link.state != "up" or self.simulator.exited)
