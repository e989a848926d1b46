"""The runner that drives a :class:`~coaxgcs.session.machine.Session` over a real link.

Threads: the session machine and the off-board loop run on the link thread (a listener of
:class:`coaxgcs.link.runner.LinkRunner` and functions posted with ``call_soon``), so a command
goes out in the same pass of the link loop that received its ATTITUDE; the calling thread posts
ticks and link reports, performs the preflight checks that block on parameter traffic, prints the
status line, and turns SIGINT and SIGTERM into an operator abort. Everything the session does is
recorded.
"""

from __future__ import annotations

import gc
import math
import queue
import sys
import threading
import time
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from coaxgcs.errors import CoaxgcsError
from coaxgcs.link.runner import LinkRunner
from coaxgcs.recorder.writer import Recorder
from coaxgcs.session.autopilot_vehicle import VehicleAdapter
from coaxgcs.session.card import StepCard
from coaxgcs.session.events import (
    Arm,
    AttitudeSample,
    CheckResult,
    CommandResult,
    ControlCycle,
    Disarm,
    Finished,
    LinkReport,
    Mark,
    OperatorAbort,
    RequestStreams,
    RunCheck,
    SendAttitudeTarget,
    SessionAction,
    SessionEvent,
    SetMode,
    Tick,
    VehicleReport,
    VehicleText,
)
from coaxgcs.session.loop_timing import LoopTimingCheck
from coaxgcs.session.machine import Phase, Session
from coaxgcs.session.offboard import ActuatorCommand, CycleRecord, OffboardLoop, RateCommand
from coaxgcs.session.results import FlightResult, step_results
from coaxgcs.session.run_log import SessionLog
from coaxgcs.session.vehicle_clock import VehicleClock
from coaxgcs.stop_signals import stop_on_signals
from coaxgcs.wire.codec import mavlink
from coaxgcs.wire.samples import Attitude, Heartbeat
from controller.params import Airframe

TICK_S = 0.005
LINK_REPORT_S = 0.25
STATUS_S = 0.2

#: A preflight check the caller performs: returns ``(ok, detail)``.
CheckFn = Callable[[], tuple[bool, str]]


class RunObserver:
    """Watches a :class:`FlightRunner` (the console does): called on the link thread, so an
    override must be quick and must not block. The defaults do nothing."""

    def on_actions(self, actions: list[SessionAction]) -> None:
        """What the session asked for after an event (marks among them)."""

    def on_sample(self, sample: AttitudeSample, run_time_s: float) -> None:
        """An ATTITUDE sample inside the run (settling or running), at its run time: the
        instant its vehicle stamp places it at, however late it was read."""

    def on_cycle(self, record: CycleRecord) -> None:
        """A control cycle of the off-board loop, as recorded."""


class FlightRunner:
    """Drives one session of ``card`` over ``link``; see the module docstring."""

    def __init__(
        self,
        link: LinkRunner,
        session: Session,
        airframe: Airframe,
        *,
        loop: OffboardLoop | None = None,
        recorder: Recorder | None = None,
        checks: Mapping[str, CheckFn] | None = None,
        on_status: Callable[[str], None] | None = None,
        vehicle: VehicleAdapter | None = None,
        clock_drift: float | None = None,
    ) -> None:
        if session.card.mode == "offboard" and loop is None:
            raise ValueError("an off-board card needs an OffboardLoop")
        self.link = link
        self.session = session
        self.card: StepCard = session.card
        self.airframe = airframe
        self.loop = loop
        self.recorder = recorder
        self.checks = dict(checks or {})
        self.on_status = on_status
        #: What the session's modes, "armed" and setpoints mean on this autopilot.
        self.vehicle_adapter = vehicle or VehicleAdapter()
        self.vehicle_adapter.fly_card(self.card.mode)
        session.safe_mode_name = self.vehicle_adapter.safe_mode_name
        self._finished = threading.Event()
        self._check_requests: queue.SimpleQueue[str] = queue.SimpleQueue()
        self._pending_commands: dict[int, str] = {}
        self._last_sample: AttitudeSample | None = None
        self._batch: list[AttitudeSample] = []  # read in this pass of the link loop, not fed yet
        self._next_link_report = 0.0
        #: The link's message rates a :class:`RequestStreams` replaced (put back at the end).
        self._restore_intervals: dict[str, float] = {}
        self._samples: list[tuple[float, float, float, float]] = []  # run time, angles
        #: Places each sample at its vehicle-clock instant on the local clock (the autopilot
        #: profile's drift allowance, as the off-board loop's).
        self._sample_clock = VehicleClock() if clock_drift is None else VehicleClock(clock_drift)
        #: Rate level: the vehicle time of the last command sent (or of the first cycle).
        self._commanded_vt: float | None = None
        self._observers: list[RunObserver] = []
        self.result: FlightResult | None = None
        self.log = SessionLog(recorder, self._vehicle_time)

    def add_observer(self, observer: RunObserver) -> None:
        """Have ``observer`` called on the link thread (add before :meth:`run`)."""
        self._observers.append(observer)

    # ------------------------------------------------------------------ calling thread

    def abort(self, reason: str = "operator abort") -> None:
        """Ask the session to abort (any thread)."""
        self.link.call_soon(lambda _now: self._feed(OperatorAbort(time.monotonic(), reason)))

    def run(self, timeout_s: float | None = None) -> FlightResult:
        """Fly the card; returns when the session finished. SIGINT and SIGTERM (in the main
        thread) become an operator abort; a second one ends the run at once."""
        # The off-board loop runs on the link thread; with the default 5 ms GIL switch interval
        # a sample that arrives while the recorder or this thread holds the GIL waits up to
        # 5 ms (measured: 4-11 ms telemetry-to-command latency). 0.5 ms keeps it near 1 ms.
        switch_interval = sys.getswitchinterval()
        sys.setswitchinterval(min(switch_interval, 0.0005))
        # No garbage-collector pause inside a card (a full collection took tens of ms here):
        # collect now, freeze what survives (the controller, the link, the recorder are
        # long-lived), and run with the collector off; it runs again once the card is over.
        gc_was_enabled = gc.isenabled()
        gc.collect()
        gc.freeze()
        gc.disable()
        try:
            return self._run(timeout_s)
        finally:
            sys.setswitchinterval(switch_interval)
            gc.unfreeze()
            if gc_was_enabled:
                gc.enable()
            gc.collect()  # the safe point: the card is over

    def _run(self, timeout_s: float | None) -> FlightResult:
        # One link serves many cards in the console: the listener goes when the card does.
        self.link.add_listener(self._on_message)
        self.link.add_pass_listener(self._end_of_pass)
        # Checks that measure (the loop's timing) start now and run while the others do.
        begun = [
            fn
            for name, fn in self.checks.items()
            if name in self.session.checks and isinstance(fn, LoopTimingCheck)
        ]
        try:
            for check in begun:
                check.begin()
            return self._fly(timeout_s)
        finally:
            for check in begun:
                check.close()
            self.link.remove_listener(self._on_message)
            self.link.remove_pass_listener(self._end_of_pass)
            if self._restore_intervals:
                self.link.request_intervals(self._restore_intervals)

    def _fly(self, timeout_s: float | None) -> FlightResult:
        self.link.call_soon(lambda _now: self._act(self.session.start(time.monotonic())))
        limit = (
            timeout_s
            if timeout_s is not None
            else self.session.sequence.end_s + self.session.timing.io_check_timeout_s + 60.0
        )
        deadline = time.monotonic() + limit
        interrupted = False
        next_status = 0.0
        with stop_on_signals() as stop:
            while not self._finished.is_set():
                try:
                    while not self._finished.wait(TICK_S):
                        now = time.monotonic()
                        self.link.call_soon(self._tick)
                        self._serve_checks()
                        if self.on_status is not None and now >= next_status:
                            next_status = now + STATUS_S
                            self.on_status(self.status_line())
                        if now > deadline:
                            self.abort(f"session did not finish within {limit:.0f} s")
                            deadline = math.inf
                except KeyboardInterrupt:
                    if interrupted:
                        raise
                    interrupted = True
                    self.abort(stop.reason("operator abort"))
        self.result = self._result()
        return self.result

    def status_line(self) -> str:
        """One line: phase, run time, roll and reference, loop counters, link."""
        s = self.session
        now = time.monotonic()
        t = s.run_time_s(now)
        parts = [f"{s.phase.value:<9}"]
        sample = self._last_sample
        if t is not None:
            ref = np.degrees(s.reference_rad(t))
            parts.append(f"t {t:6.2f}s")
            if sample is not None:
                parts.append(f"roll {math.degrees(float(sample.angles_rad[0])):+6.2f}°")
            parts.append(f"ref {ref[0]:+6.2f}°")
        if self.loop is not None:
            c = self.loop.counters
            parts.append(f"cmd {c.sent} stale {c.stale} fallback {c.fallbacks} guard {c.guarded}")
        h = self.link.health()
        if self.vehicle_adapter.status():
            parts.append(self.vehicle_adapter.status())
        parts.append(
            f"link {'up' if h.link_up else 'DOWN'} att {h.rates_hz.get('ATTITUDE', 0):.0f}Hz"
        )
        return " | ".join(parts)

    def _serve_checks(self) -> None:
        while True:
            try:
                name = self._check_requests.get_nowait()
            except queue.Empty:
                return
            fn = self.checks.get(name)
            if fn is None:
                ok, detail = False, "the ground station cannot perform this check"
            else:
                try:
                    ok, detail = fn()
                except CoaxgcsError as exc:  # a parameter or link failure fails the check
                    ok, detail = False, str(exc)
            result = CheckResult(time.monotonic(), name, ok, detail)
            self.link.call_soon(lambda _now, r=result: self._feed(r))  # type: ignore[misc]

    # ------------------------------------------------------------------ link thread

    def _tick(self, _now: float) -> None:
        now = time.monotonic()
        self._feed(Tick(now))
        vehicle = self.link.vehicle
        if vehicle is not None:  # the adapter's own setpoints (ArduPilot's take-off)
            for msg in self.vehicle_adapter.tick(
                now, self._boot_ms(now), vehicle.system_id, vehicle.component_id
            ):
                self.link.protocol.send(msg, now)
        if now >= self._next_link_report:
            self._next_link_report = now + LINK_REPORT_S
            # A snapshot of now (this runs on the link thread): its rates and its flag belong
            # together. The runner's periodic snapshot is up to a health interval old, and its
            # rates with the protocol's newer flag had preflight judge a window from before the
            # card's rates were asked (57.5 Hz of a 50 Hz stream).
            h = self.link.protocol.health(now)
            detail = "" if self.link.link_up else "no heartbeat"
            self._feed(
                LinkReport(now, self.link.link_up, dict(h.rates_hz), detail, h.rates_measured)
            )

    def _feed(self, event: SessionEvent) -> None:
        self._act(self.session.handle(event))

    def _on_message(self, msg: Any, _ground_ns: int) -> None:
        now = self.link.message_read_s  # when it was read: latency counts from there
        kind = msg.get_type()
        sample = self.link.message_sample  # decoded once by the link, for every consumer
        event: SessionEvent
        self.vehicle_adapter.observe(msg, now)
        if isinstance(sample, Attitude):
            event = AttitudeSample(
                now,
                sample.vehicle_time_s,
                np.array(sample.angles_rad, dtype=float),
                np.array(sample.rates_rad_s, dtype=float),
            )
            self._last_sample = event
            # A step's response is judged on the vehicle's clock: a sample read late (this
            # process descheduled, samples waiting in the socket) keeps its own instant instead
            # of the burst's read time, which would date a crossing during the stall late.
            self._sample_clock.observe(sample.vehicle_time_s, now)
            at = self._sample_clock.local_time_of(sample.vehicle_time_s)
            t = self.session.run_time_s(at if math.isfinite(at) else now)
            # Placed so, a sample read just after the armed HEARTBEAT (itself dated by its read)
            # may fall a fraction of a millisecond before the run began: it is not in the run.
            running = self.session.phase in (Phase.SETTLING, Phase.RUNNING)
            if t is not None and t >= 0.0 and running:
                a = event.angles_rad
                self._samples.append((t, float(a[0]), float(a[1]), float(a[2])))
                for obs in self._observers:
                    obs.on_sample(event, t)
            if self.loop is not None:
                self.loop.observe(event)
            # Handed to the session at the end of the link's pass, once everything waiting was
            # read: after a stall the loop then knows the newest sample and controls that one.
            self._batch.append(event)
            return
        elif isinstance(sample, Heartbeat):
            mode = self.vehicle_adapter.mode_name(sample.custom_mode)
            event = VehicleReport(now, sample.armed, mode)
        elif kind == "COMMAND_ACK":
            name = self._pending_commands.pop(int(msg.command), None)
            if name is None:
                return
            accepted = msg.result == mavlink.MAV_RESULT_ACCEPTED
            result = mavlink.enums["MAV_RESULT"].get(msg.result)
            detail = result.name if result is not None else f"result {msg.result}"
            event = CommandResult(now, name, accepted, detail)
        elif kind == "STATUSTEXT":
            text = msg.text.decode(errors="replace") if isinstance(msg.text, bytes) else msg.text
            event = VehicleText(now, int(msg.severity), str(text).rstrip("\x00"))
        else:
            return
        for translated in self.vehicle_adapter.filter(event):
            self._feed(translated)

    def _end_of_pass(self, _now: float) -> None:
        batch, self._batch = self._batch, []
        for sample in batch:
            self._feed(sample)

    def _act(self, actions: list[SessionAction]) -> None:
        now = time.monotonic()
        for obs in self._observers:
            obs.on_actions(actions)
        for action in actions:
            if isinstance(action, ControlCycle):
                self._control(action, now)
            elif isinstance(action, SendAttitudeTarget):
                self._send_attitude_target(action, now)
            elif isinstance(action, Mark):
                self.log.mark(action)
            elif isinstance(action, SetMode):
                self._command(mavlink.MAV_CMD_DO_SET_MODE, f"mode:{action.mode}", now,
                              *self.vehicle_adapter.mode_params(action.mode))  # fmt: skip
            elif isinstance(action, Arm):
                self._command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, "arm", now, 1.0)
            elif isinstance(action, Disarm):
                self._command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, "disarm", now, 0.0)
            elif isinstance(action, RunCheck):
                self._check_requests.put(action.name)
            elif isinstance(action, RequestStreams):
                self._request_streams(action)
            elif isinstance(action, Finished):
                self._finished.set()

    def _request_streams(self, action: RequestStreams) -> None:
        if action.again:  # the same rates, asked again (another client changed them)
            self.link.protocol.reassert_intervals(action.rates_hz)
            return
        # The link's own rates (the console's, for its plots) come back when the card ends.
        before = self.link.requested_intervals_hz
        changed = [name for name, hz in action.rates_hz.items() if before.get(name, hz) != hz]
        self._restore_intervals = {name: before[name] for name in changed}
        self.link.protocol.request_intervals(
            {**self.vehicle_adapter.extra_streams, **action.rates_hz}
        )  # on the link thread already

    def _command(self, command: int, name: str, now: float, *params: float) -> None:
        vehicle = self.link.vehicle
        if vehicle is None:
            return
        p = [*params, *([0.0] * (7 - len(params)))]
        self._pending_commands[command] = name
        msg = mavlink.MAVLink_command_long_message(
            vehicle.system_id, vehicle.component_id, command, 0, *p
        )
        self.link.protocol.send(msg, now)  # on the link thread: goes out in this pass

    def _vehicle_time(self, now: float) -> float | None:
        s = self._last_sample
        return None if s is None else s.vehicle_time_s + (now - s.now_s)

    def _boot_ms(self, now: float) -> int:
        vt = self._vehicle_time(now)
        return 0 if vt is None else int(vt * 1000) & 0xFFFFFFFF

    def _send_attitude_target(self, action: SendAttitudeTarget, now: float) -> None:
        vehicle = self.link.vehicle
        if vehicle is None:
            return
        msg = self.vehicle_adapter.attitude_target(
            self._boot_ms(now), vehicle.system_id, vehicle.component_id, action.reference_rad
        )
        self.link.protocol.send(msg, now)
        if action.run_time_s >= 0:
            self.log.reference(action.reference_rad, action.run_time_s, now)

    def _control(self, action: ControlCycle, now: float) -> None:
        assert self.loop is not None
        vehicle = self.link.vehicle
        loop = self.loop
        sample = action.sample
        cmd, rec = loop.on_attitude(sample, action.reference_rad, action.run_time_s)
        msg: Any = None
        if isinstance(cmd, RateCommand) and vehicle is not None:
            try:  # SET_ATTITUDE_TARGET body rates (ArduPilot); its builder refuses bad rates too
                msg = self.vehicle_adapter.rate_target(
                    int(cmd.vehicle_time_s * 1000), vehicle.system_id, vehicle.component_id,
                    cmd.rates_rad_s,
                )  # fmt: skip
            except ValueError as exc:
                if rec is not None:
                    age = loop.age_s(sample, time.monotonic())
                    rec = loop.withdraw(rec, age, f"guard: {exc}", guarded=True)
                cmd = None
        elif isinstance(cmd, ActuatorCommand) and vehicle is not None:
            controls = [float(c) for c in cmd.controls] + [0.0] * 5
            msg = mavlink.MAVLink_set_actuator_control_target_message(
                int(cmd.vehicle_time_s * 1e6), 0, vehicle.system_id, vehicle.component_id, controls
            )
        if msg is not None:
            # Written at once, the sample's age judged again right before the write: a process
            # stopped after the loop's own check must not send the command when it wakes.
            def fresh() -> bool:
                return loop.age_s(sample, time.monotonic()) <= loop.stale_after_s

            if not self.link.send_now(msg, time.monotonic(), fresh) and rec is not None:
                rec = loop.withdraw(rec, loop.age_s(sample, time.monotonic()))
        if cmd is not None and vehicle is None and rec is not None:
            # The loop counted it sent; with no vehicle nothing went out: the log must say so.
            rec = loop.withdraw(rec, loop.age_s(sample, time.monotonic()), "not sent: no vehicle")
        if rec is not None and loop.rate_level:
            self._watch_command_silence(rec, now)
        if rec is not None:
            for obs in self._observers:
                obs.on_cycle(rec)
        if rec is not None:
            self.log.cycle(rec, now)
        self.log.reference(action.reference_rad, action.run_time_s, now)

    def _watch_command_silence(self, rec: CycleRecord, now: float) -> None:
        """At rate level, no command for longer than the card's link-silence limit (vehicle
        time) aborts the card. This SITL's off-board timeout changes its mode, which the
        session sees; ArduPilot's GUID_TIMEOUT only levels the vehicle in the same mode, so a
        card whose commands were all held back as stale would otherwise "complete" flown by
        nobody (seen on the SITL at load 12: 240 stale cycles, 0 sent, outcome completed)."""
        if rec.sent or self._commanded_vt is None:
            self._commanded_vt = rec.vehicle_time_s
            return
        silent_s = rec.vehicle_time_s - self._commanded_vt
        limit = self.card.limits.max_link_silence_s
        if silent_s > limit and self.session.phase in (Phase.SETTLING, Phase.RUNNING):
            why = (
                f"off-board commands: none sent for {silent_s:.2f} s of vehicle time (limit "
                f"{limit:g} s; last: {rec.reason or 'not sent'})"
            )
            self._commanded_vt = math.inf  # once
            self._feed(OperatorAbort(now, why))  # the session's abort path, with this reason

    # ------------------------------------------------------------------ results

    def _result(self) -> FlightResult:
        s = self.session
        counters = dict(vars(self.loop.counters)) if self.loop is not None else {}
        return FlightResult(
            outcome=s.outcome or "aborted",
            reason=s.reason,
            checks=list(s.check_results),
            steps=step_results(s, np.array(self._samples).reshape(-1, 4)),
            counters=counters,
            safe_state=s.safing.summary if s.safing is not None else "",
            safe_confirmed=s.safing is None or s.safing.confirmed,
        )
