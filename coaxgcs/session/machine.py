"""The flight-test session as a sans-IO state machine.

``preflight -> arming -> settling -> running -> safing -> done``. The machine takes events
(:mod:`coaxgcs.session.events`: telemetry samples, link reports, heartbeats, acks, check results,
operator aborts, ticks) and returns actions (commands, control cycles, log marks). It owns no
socket and reads no clock: every event carries its time, so tests drive it with a fake clock
and a fake vehicle, and one runner (:mod:`coaxgcs.session.runner`) drives it for real.

Safety rules it enforces:

- a failed preflight check names itself and nothing is armed;
- any abort limit, a link silence longer than the card allows, the vehicle leaving the card's
  mode or disarming by itself, and an operator abort all end the run into the vehicle's safe
  state (the on-board level ``hold`` mode, then disarm unless the card says
  ``on_abort = "hold"``), with the reason logged; the safing commands are re-sent until the
  vehicle's own reports confirm them or ``safing_give_up_s`` passes (:mod:`.safing`), and the
  end says which;
- off-board control cycles are asked only for fresh samples, and never after an abort.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from coaxgcs.session.card import StepCard, require_positive_fields
from coaxgcs.session.events import (
    Arm,
    AttitudeSample,
    CheckResult,
    CommandResult,
    ControlCycle,
    Finished,
    LinkReport,
    Mark,
    OperatorAbort,
    Outcome,
    RequestStreams,
    RunCheck,
    SendAttitudeTarget,
    SessionAction,
    SessionEvent,
    SetMode,
    VehicleReport,
    VehicleText,
)
from coaxgcs.session.flight_limits import limit_exceeded, unsettled
from coaxgcs.session.preflight import IO_CHECKS, judge, preflight_checks
from coaxgcs.session.rate_guard import RateGuard
from coaxgcs.session.safing import Safing, SafingConfig
from coaxgcs.session.timeline import FloatArray, StepSequence
from controller.angles import wrap_pi

#: Messages asked for at the card's telemetry rate.
STREAMS = ("ATTITUDE", "SERVO_OUTPUT_RAW", "ATTITUDE_TARGET")

SEVERITY_CRITICAL = 2
SEVERITY_ERROR = 3
SEVERITY_WARNING = 4
SEVERITY_INFO = 6


class Phase(enum.Enum):
    """Where the session is."""

    IDLE = "idle"
    PREFLIGHT = "preflight"
    ARMING = "arming"
    SETTLING = "settling"
    RUNNING = "running"
    SAFING = "safing"
    DONE = "done"


@dataclass(frozen=True)
class SessionTiming:
    """How long the machine waits for things that are not in the card."""

    #: Link and rate checks: how long they may take to pass (rates need a measuring window).
    check_timeout_s: float = 5.0
    #: Parameter verification, gain upload, disturbance set-up (the runner does the I/O).
    io_check_timeout_s: float = 60.0
    arm_timeout_s: float = 3.0
    #: Off-board: from armed until the vehicle reports the off-board mode.
    mode_timeout_s: float = 1.5
    #: Safing: how long HOLD and DISARM are re-sent, unconfirmed, before giving up (the
    #: vehicle's state is then reported unknown), and how often they go out again.
    safing_give_up_s: float = 30.0
    safing_resend_s: float = 0.25
    #: Off-board input rate: judged over this much vehicle time against the card's
    #: ``min_rate_share`` of its telemetry rate; when short, the rates are asked again and the
    #: run aborts unless they are back within ``rate_recovery_s``.
    rate_window_s: float = 0.2
    rate_recovery_s: float = 0.3
    #: Preflight "vehicle still": largest |rate| on the ground.
    still_rate_deg_s: float = 10.0

    def __post_init__(self) -> None:
        require_positive_fields(self)


class Session:
    """One flight test of one card. Feed :meth:`start` once, then :meth:`handle` every event."""

    def __init__(self, card: StepCard, timing: SessionTiming | None = None) -> None:
        self.card = card
        self.timing = timing or SessionTiming()
        self.sequence = StepSequence(card)
        self.checks = preflight_checks(card)
        self.phase = Phase.IDLE
        self.outcome: Outcome | None = None
        self.reason = ""
        #: The vehicle's name of the safe state, for the safing summary (the runner sets it
        #: from its vehicle adapter: LAND on ArduPilot).
        self.safe_mode_name = "HOLD"
        self.check_results: list[tuple[str, bool, str]] = []
        self.armed_at_s: float | None = None
        #: The vehicle's heading when it armed (rad): the card's yaw is relative to it, so a
        #: card holds the heading the vehicle has instead of turning it to north (yaw 0).
        self.heading_rad = 0.0
        self.last_sample: AttitudeSample | None = None
        self._moving = self.sequence.moving_axes()
        self._ref_period_s = 1.0 / card.reference_rate_hz
        self._link: LinkReport | None = None
        self._vehicle: VehicleReport | None = None
        self._check_index = 0
        self._check_started_s = 0.0
        self._check_requested = False
        self._check_detail = ""
        self._phase_started_s = 0.0
        self._mode_confirmed = False
        self._onboard_acked = False  # the SetMode("onboard") sent with Arm was accepted
        self._next_ref_s = 0.0
        self._marks_done_s = -math.inf
        self._safing_outcome: Outcome = "aborted"
        #: The safing commands and their confirmation (None until safing begins).
        self.safing: Safing | None = None
        self.rate_guard = RateGuard(
            card.telemetry_rate_hz, card.min_rate_share, self.timing.rate_window_s
        )
        self._rate_short_since: float | None = None

    # ----------------------------------------------------------------------------------------
    # Public API

    @property
    def finished(self) -> bool:
        """True once :class:`Finished` was emitted."""
        return self.phase is Phase.DONE

    def run_time_s(self, now_s: float) -> float | None:
        """Seconds since the vehicle reported armed (None before)."""
        return None if self.armed_at_s is None else now_s - self.armed_at_s

    def reference_rad(self, run_time_s: float) -> FloatArray:
        """The attitude reference at ``run_time_s``: the card's, its yaw taken from the
        heading at arming (:attr:`heading_rad`) and wrapped to [-pi, pi]."""
        ref = self.sequence.reference_rad(run_time_s)
        ref[2] = wrap_pi(ref[2] + self.heading_rad)
        return ref

    def start(self, now_s: float) -> list[SessionAction]:
        """Begin preflight: ask for the telemetry streams and start checking."""
        if self.phase is not Phase.IDLE:
            raise RuntimeError("a session starts once")
        rate = self.card.telemetry_rate_hz
        out: list[SessionAction] = [
            RequestStreams({name: rate for name in STREAMS}),
            Mark(now_s, "session_start", f"card {self.card.name!r}, {self.card.mode}"),
        ]
        self._enter(Phase.PREFLIGHT, now_s)
        self._check_started_s = now_s
        out += self._advance_preflight(now_s)
        return out

    def abort(self, now_s: float, reason: str = "operator abort") -> list[SessionAction]:
        """The operator's abort (API, SIGINT): same as an :class:`OperatorAbort` event."""
        return self.handle(OperatorAbort(now_s, reason))

    def handle(self, event: SessionEvent) -> list[SessionAction]:
        """Take one event, return what to do now."""
        if self.phase in (Phase.IDLE, Phase.DONE):
            return []
        now = event.now_s
        out: list[SessionAction] = []
        if isinstance(event, AttitudeSample):
            self.last_sample = event
        elif isinstance(event, LinkReport):
            self._link = event
        elif isinstance(event, VehicleReport):
            self._vehicle = event
        elif isinstance(event, VehicleText):
            sev = min(event.severity, SEVERITY_INFO)
            out.append(Mark(now, "statustext", event.text, severity=sev))
        elif isinstance(event, OperatorAbort):
            return out + self._abort(now, event.reason)

        if self.phase is Phase.PREFLIGHT:
            if isinstance(event, CheckResult):
                out += self._on_check_result(event)
            if self.phase is Phase.PREFLIGHT:
                out += self._advance_preflight(now)
        elif self.phase is Phase.ARMING:
            out += self._arming(event)
        elif self.phase in (Phase.SETTLING, Phase.RUNNING):
            out += self._flying(event)
        elif self.phase is Phase.SAFING:
            out += self._safing(event)
        return out

    # ----------------------------------------------------------------------------------------
    # Preflight

    def _advance_preflight(self, now: float) -> list[SessionAction]:
        out: list[SessionAction] = []
        while self.phase is Phase.PREFLIGHT and self._check_index < len(self.checks):
            name = self.checks[self._check_index]
            if name in IO_CHECKS:
                if not self._check_requested:
                    self._check_requested = True
                    out.append(RunCheck(name))
                if now - self._check_started_s > self.timing.io_check_timeout_s:
                    return out + self._fail_check(now, name, "no answer in time")
                return out
            ok, detail = judge(
                name, now, self.card, link=self._link, vehicle=self._vehicle,
                sample=self.last_sample, still_rate_deg_s=self.timing.still_rate_deg_s,
            )  # fmt: skip
            if ok:
                out += self._pass_check(now, name, detail)
                continue
            self._check_detail = detail
            if now - self._check_started_s > self.timing.check_timeout_s:
                return out + self._fail_check(now, name, detail)
            return out
        if self.phase is Phase.PREFLIGHT:
            out += self._begin_arming(now)
        return out

    def _on_check_result(self, event: CheckResult) -> list[SessionAction]:
        if self._check_index >= len(self.checks) or event.name != self.checks[self._check_index]:
            return []  # a late or unasked answer
        if event.ok:
            return self._pass_check(event.now_s, event.name, event.detail)
        return self._fail_check(event.now_s, event.name, event.detail)

    def _pass_check(self, now: float, name: str, detail: str) -> list[SessionAction]:
        self.check_results.append((name, True, detail))
        self._check_index += 1
        self._check_started_s = now
        self._check_requested = False
        return [Mark(now, "check_passed", f"{name}: {detail}", {"check": name})]

    def _fail_check(self, now: float, name: str, detail: str) -> list[SessionAction]:
        self.check_results.append((name, False, detail))
        reason = f"preflight check {name} failed: {detail}"
        return [
            Mark(now, "check_failed", reason, {"check": name}, SEVERITY_ERROR),
            *self._finish(now, "preflight_failed", reason),
        ]

    # ----------------------------------------------------------------------------------------
    # Arming, settling, running

    def _begin_arming(self, now: float) -> list[SessionAction]:
        self._enter(Phase.ARMING, now)
        return [
            Mark(now, "arming", "preflight passed; arming in on-board level hold"),
            SetMode("onboard"),
            Arm(),
        ]

    def _arming(self, event: SessionEvent) -> list[SessionAction]:
        now = event.now_s
        if isinstance(event, CommandResult) and event.command == "mode:onboard" and event.accepted:
            self._onboard_acked = True
        armed_ack = isinstance(event, CommandResult) and event.command == "arm" and event.accepted
        if (isinstance(event, VehicleReport) and event.armed) or armed_ack:
            self.armed_at_s = now
            yaw = float(self.last_sample.angles_rad[2]) if self.last_sample is not None else 0.0
            self.heading_rad = yaw if math.isfinite(yaw) else 0.0
            self._enter(Phase.SETTLING, now)
            out: list[SessionAction] = [Mark(now, "armed", "vehicle armed; settling")]
            if self.card.mode == "offboard":
                out.append(SetMode("offboard"))
            else:
                vehicle = self._vehicle
                in_onboard = vehicle is not None and vehicle.mode == "onboard"
                self._mode_confirmed = self._onboard_acked or in_onboard
            self._next_ref_s = now
            return out + self._flying(event)
        if isinstance(event, CommandResult) and event.command == "arm" and not event.accepted:
            return self._abort(now, f"arming refused: {event.detail or 'no reason given'}")
        if now - self._phase_started_s > self.timing.arm_timeout_s:
            return self._abort(now, f"vehicle did not arm within {self.timing.arm_timeout_s:g} s")
        return self._check_link(now)

    def _flying(self, event: SessionEvent) -> list[SessionAction]:
        now = event.now_s
        assert self.armed_at_s is not None
        t = now - self.armed_at_s
        out: list[SessionAction] = []
        if isinstance(event, VehicleReport):
            if not event.armed:
                return self._abort(now, "the vehicle disarmed by itself")
            if event.mode == self.card.mode:
                self._mode_confirmed = True
            elif self._mode_confirmed:
                return self._abort(
                    now, f"the vehicle left {self.card.mode} mode for {event.mode} (its failsafe)"
                )
        if isinstance(event, CommandResult) and event.command == f"mode:{self.card.mode}":
            if not event.accepted:
                return self._abort(now, f"mode {self.card.mode} refused: {event.detail}")
            self._mode_confirmed = True
        if isinstance(event, LinkReport) and not event.connected:
            return self._abort(now, f"link lost: {event.detail or 'heartbeat timeout'}")
        lost = self._check_link(now)
        if lost:
            return lost
        if not self._mode_confirmed and t > self.timing.mode_timeout_s:
            return self._abort(
                now,
                f"the vehicle did not enter {self.card.mode} mode within "
                f"{self.timing.mode_timeout_s:g} s",
            )
        if isinstance(event, AttitudeSample):
            exceeded = limit_exceeded(self.card, event, self.reference_rad(t), self._moving)
            if exceeded:
                return self._abort(now, exceeded)
        if self.card.mode == "offboard":
            out += self._watch_rate(event)
            if self.phase not in (Phase.SETTLING, Phase.RUNNING):
                return out  # aborted

        if self.phase is Phase.SETTLING and t >= self.sequence.settle_end_s:
            why = unsettled(self.card, self.last_sample, t)
            if why:
                return self._abort(now, why)
            self._enter(Phase.RUNNING, now)
            out.append(
                Mark(now, "run_start", f"settled; running {len(self.sequence.maneuvers)} maneuvers")
            )
        if self.phase is Phase.RUNNING:
            out += self._step_marks(min(t, self.sequence.end_s))

        reference = self.reference_rad(t)
        if self.card.mode == "offboard" and isinstance(event, AttitudeSample):
            out.append(ControlCycle(event, reference, t))
        if self.card.mode == "onboard" and now >= self._next_ref_s:
            out.append(SendAttitudeTarget(reference, t))
            self._next_ref_s += self._ref_period_s
            if self._next_ref_s <= now:  # fell behind: skip, never burst
                self._next_ref_s = now + self._ref_period_s

        if self.phase is Phase.RUNNING and t >= self.sequence.end_s:
            out.append(Mark(now, "card_complete", f"card {self.card.name!r} complete"))
            out += self._begin_safing(now, "completed", disarm=True)
        return out

    def _watch_rate(self, event: SessionEvent) -> list[SessionAction]:
        """The off-board loop's input rate (see SessionTiming.rate_window_s)."""
        now = event.now_s
        guard = self.rate_guard
        if isinstance(event, AttitudeSample):
            guard.observe(event.vehicle_time_s)
            short = guard.short()
            if short and self._rate_short_since is None:
                self._rate_short_since = now
                rate = self.card.telemetry_rate_hz
                text = (
                    f"ATTITUDE at {guard.rate_hz() or 0:.0f} Hz over "
                    f"{guard.window_s:g} s, below {guard.needed_hz:.0f} Hz "
                    f"({100 * guard.share:.0f} % of {rate:g} Hz): asking again"
                )
                return [
                    Mark(now, "rate_shortfall", text, severity=SEVERITY_WARNING),
                    RequestStreams({name: rate for name in STREAMS}, again=True),
                ]
            if not short and self._rate_short_since is not None:
                back = now - self._rate_short_since
                self._rate_short_since = None
                return [Mark(now, "rate_recovered", f"ATTITUDE rate back after {back:.2f} s")]
        since = self._rate_short_since
        if since is not None and now - since > self.timing.rate_recovery_s:
            got = guard.rate_hz()
            return self._abort(
                now,
                f"telemetry rate: ATTITUDE at {got or 0:.0f} Hz, below {guard.needed_hz:.0f} Hz, "
                f"not back {self.timing.rate_recovery_s:g} s after asking again",
            )
        return []

    def _check_link(self, now: float) -> list[SessionAction]:
        silence = self.card.limits.max_link_silence_s
        last = self.last_sample.now_s if self.last_sample is not None else self._phase_started_s
        if now - last > silence:
            return self._abort(
                now, f"link lost: no telemetry for {now - last:.2f} s (limit {silence:g} s)"
            )
        return []

    def _step_marks(self, t: float) -> list[SessionAction]:
        assert self.armed_at_s is not None
        out: list[SessionAction] = []
        for at, what, m in self.sequence.marks_between(self._marks_done_s, t):
            data = {
                "run_time_s": at,
                "axis": m.axis,
                "index": m.index,
                "maneuver": m.kind,
                "from_rad": m.from_rad,
                "to_rad": m.to_rad,
                "start_s": m.start_s,
                "end_s": m.end_s,
            }
            out.append(Mark(self.armed_at_s + at, f"step_{what}", f"{what} {m.label}", data))
        self._marks_done_s = max(self._marks_done_s, t)
        return out

    # ----------------------------------------------------------------------------------------
    # Abort and safing

    def _abort(self, now: float, reason: str) -> list[SessionAction]:
        if self.phase in (Phase.IDLE, Phase.PREFLIGHT):
            return [
                Mark(now, "abort", f"{reason} (before arming)", severity=SEVERITY_CRITICAL),
                *self._finish(now, "aborted", reason),
            ]
        if self.phase in (Phase.SAFING, Phase.DONE):
            return []
        self.reason = reason
        out: list[SessionAction] = [Mark(now, "abort", reason, severity=SEVERITY_CRITICAL)]
        return out + self._begin_safing(now, "aborted", disarm=self.card.on_abort == "disarm")

    def _begin_safing(self, now: float, outcome: Outcome, *, disarm: bool) -> list[SessionAction]:
        self._safing_outcome = outcome
        self._enter(Phase.SAFING, now)
        cfg = SafingConfig(self.timing.safing_resend_s, self.timing.safing_give_up_s)
        self.safing = Safing(disarm=disarm, config=cfg, safe_mode_name=self.safe_mode_name)
        # Re-sent until the vehicle itself confirms them: a command sent into an outage is lost.
        return self.safing.start(now)

    def _safing(self, event: SessionEvent) -> list[SessionAction]:
        assert self.safing is not None
        now = event.now_s
        out = self.safing.handle(event)
        if not self.safing.done:
            return out
        reason = self.reason or "card complete"
        summary = self.safing.summary
        if self.safing.confirmed:
            kind = "disarmed" if self.safing.disarm else "hold_confirmed"
            return [
                *out,
                Mark(now, kind, summary),
                *self._finish(now, self._safing_outcome, reason),
            ]
        return [
            *out,
            Mark(now, "safe_state_unconfirmed", summary, severity=SEVERITY_CRITICAL),
            *self._finish(now, "aborted", f"{reason}; {summary}"),
        ]

    def _finish(self, now: float, outcome: Outcome, reason: str) -> list[SessionAction]:
        self.outcome = outcome
        self.reason = reason
        self._enter(Phase.DONE, now)
        return [
            Mark(now, "session_end", f"{outcome}: {reason}", {"outcome": outcome}),
            Finished(outcome, reason),
        ]

    def _enter(self, phase: Phase, now: float) -> None:
        self.phase = phase
        self._phase_started_s = now
