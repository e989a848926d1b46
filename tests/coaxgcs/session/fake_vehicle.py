"""A fake vehicle and a fake clock for the session machine's tests.

The vehicle answers the machine's actions the way the MAVLink contract says a vehicle does
(acks, heartbeats at 1 Hz, ATTITUDE at its rate, link reports), with a plain second-order roll
response to whatever it is asked to track. Off-board control cycles stand for the off-board
loop: the fake vehicle tracks the reference the cycle carried. Faults are switches.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from coaxgcs.session.events import (
    Arm,
    AttitudeSample,
    CheckResult,
    CommandResult,
    ControlCycle,
    Disarm,
    Finished,
    LinkReport,
    RequestStreams,
    RunCheck,
    SendAttitudeTarget,
    SessionAction,
    SessionEvent,
    SetMode,
    Tick,
    VehicleMode,
    VehicleReport,
)
from coaxgcs.session.machine import Session


@dataclass
class FakeVehicle:
    rate_hz: float = 100.0
    heartbeat_hz: float = 1.0
    link_report_hz: float = 4.0
    tilt_rad: float = 0.0
    yaw_rad: float = 0.0  # the heading it stands at (and keeps)
    refuse_arm: str | None = None
    failing_check: str | None = None
    connected: bool = True
    silent_from_s: float = math.inf  # no ATTITUDE and no link reports from then on
    silent_until_s: float = math.inf  # ... until then (the link comes back)
    kick_at_s: float = math.inf  # a roll-rate kick (rad/s) at that time
    kick_rad_s: float = 0.0
    failsafe_at_s: float = math.inf  # leaves off-board mode on its own at that time
    natural_hz: float = 2.0
    #: Another client sets ATTITUDE to ``dropped_rate_hz`` at that time; a RequestStreams
    #: (asked again) puts the rate back when ``restores_on_request``.
    rate_drop_at_s: float = math.inf
    dropped_rate_hz: float = 10.0
    restores_on_request: bool = True
    _dropped: bool = False
    #: Link reports say the rates were measured after the interval requests from then on.
    rates_measured_from_s: float = 0.0
    armed: bool = False
    mode: VehicleMode = "onboard"
    roll: float = 0.0
    p: float = 0.0
    target: float = 0.0
    last_offboard_s: float = -math.inf
    _next_sample_s: float = 0.0
    _next_heartbeat_s: float = 0.0
    _next_link_s: float = 0.0
    _kicked: bool = False
    vehicle_time_s: float = 100.0
    log: list[tuple[float, SessionAction]] = field(default_factory=list)

    def apply(self, action: SessionAction, now: float) -> list[SessionEvent]:
        self.log.append((now, action))
        if self.silent(now):  # the link is gone both ways
            return []
        if isinstance(action, RequestStreams) and action.again and self.restores_on_request:
            self._dropped = False
            self.rate_drop_at_s = math.inf
        if isinstance(action, RunCheck):
            ok = action.name != self.failing_check
            return [CheckResult(now, action.name, ok, "ok" if ok else "value mismatch: MPC_N")]
        if isinstance(action, Arm):
            if self.refuse_arm:
                return [CommandResult(now, "arm", False, self.refuse_arm)]
            self.armed = True
            return [CommandResult(now, "arm", True)]
        if isinstance(action, Disarm):
            self.armed = False
            return [CommandResult(now, "disarm", True)]
        if isinstance(action, SetMode):
            self.mode = action.mode
            return [CommandResult(now, f"mode:{action.mode}", True)]
        if isinstance(action, SendAttitudeTarget) and self.mode == "onboard":
            self.target = float(action.reference_rad[0])
        if isinstance(action, ControlCycle) and self.mode == "offboard":
            self.target = float(action.reference_rad[0])
            self.last_offboard_s = now
        return []

    def silent(self, now: float) -> bool:
        return self.silent_from_s <= now < self.silent_until_s

    def step(self, now: float, dt: float) -> list[SessionEvent]:
        if self.armed:
            wn = 2 * math.pi * self.natural_hz
            acc = wn * wn * (self.target - self.roll) - 2 * 0.8 * wn * self.p
            self.p += acc * dt
            self.roll += self.p * dt
            if now >= self.kick_at_s and not self._kicked:
                self._kicked = True
                self.p += self.kick_rad_s
            if now >= self.failsafe_at_s and self.mode == "offboard":
                self.mode = "hold"
                self.target = 0.0
        self.vehicle_time_s += dt
        out: list[SessionEvent] = []
        silent = self.silent(now)
        if now >= self.rate_drop_at_s and not self._dropped:
            self._dropped = True
            self.rate_drop_at_s = math.inf
        if now >= self._next_sample_s and not silent:
            self._next_sample_s += 1.0 / (self.dropped_rate_hz if self._dropped else self.rate_hz)
            angles = np.array([self.roll + self.tilt_rad, 0.0, self.yaw_rad])
            out.append(AttitudeSample(now, self.vehicle_time_s, angles, np.array([self.p, 0, 0])))
        if now >= self._next_heartbeat_s and not silent:
            self._next_heartbeat_s += 1.0 / self.heartbeat_hz
            out.append(VehicleReport(now, self.armed, self.mode))
        if now >= self._next_link_s and not silent:
            self._next_link_s += 1.0 / self.link_report_hz
            rates = {"ATTITUDE": self.rate_hz, "SERVO_OUTPUT_RAW": self.rate_hz}
            detail = "" if self.connected else "no heartbeat for 3.0 s"
            measured = now >= self.rates_measured_from_s
            out.append(LinkReport(now, self.connected, rates, detail, measured))
        return out


@dataclass
class Run:
    """What a driven session did: every action with its time."""

    actions: list[tuple[float, SessionAction]]
    finished: Finished | None

    def of(self, kind: type) -> list[tuple[float, SessionAction]]:
        return [(t, a) for t, a in self.actions if isinstance(a, kind)]


def drive(
    session: Session,
    vehicle: FakeVehicle,
    *,
    until_s: float = 30.0,
    dt: float = 0.001,
    abort_at_s: float | None = None,
) -> Run:
    """Run the machine against the vehicle on a fake clock until it finishes (or ``until_s``)."""
    actions: list[tuple[float, SessionAction]] = []
    finished: Finished | None = None

    def feed(now: float, produced: list[SessionAction]) -> None:
        nonlocal finished
        queue = list(produced)
        while queue:
            action = queue.pop(0)
            actions.append((now, action))
            if isinstance(action, Finished):
                finished = action
            for ev in vehicle.apply(action, now):
                queue.extend(session.handle(ev))

    now = 0.0
    feed(now, session.start(now))
    steps = int(until_s / dt)
    for i in range(1, steps + 1):
        now = i * dt
        if abort_at_s is not None and now >= abort_at_s:
            abort_at_s = None
            feed(now, session.abort(now, "operator abort (test)"))
        for ev in [*vehicle.step(now, dt), Tick(now)]:
            feed(now, session.handle(ev))
        if finished is not None:
            break
    return Run(actions, finished)
