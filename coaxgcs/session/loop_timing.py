"""Preflight: can this machine, loaded as it is now, keep the vehicle's off-board timeout?

For about two seconds (at least :data:`MIN_SAMPLES` samples, at most :data:`MAX_DURATION_S`,
counted from the session's start: :class:`LoopTimingCheck`), on
the link thread where the off-board loop runs, each pass that read an ATTITUDE steps a
controller of its own (the flight's stays untouched) on the newest sample and
measures, on the vehicle's clock (:class:`~coaxgcs.session.vehicle_clock.VehicleClock`), how old
that sample is when the step is done: the wait before the link thread read it (the scheduler,
the GIL, other processes) plus the work. That is what the vehicle sees of the loop: a command
every control period plus that delay; it fails safe when none came for its off-board timeout
(the autopilot profile's failsafe parameter, :func:`offboard_timeout`: ``FS_OFFB_TO_MS`` on this
SITL, ``GUID_TIMEOUT`` on ArduPilot, ``COM_OF_LOSS_T`` on PX4).

:func:`judge` refuses, with the measured p99, when the control period plus twice the p99 (the
margin) does not fit in the timeout, or when the p99 is past the loop's stale limit (commands
would then be held back as stale, routinely). The flight's own delays run higher than this
measure (its cycle records and the recorder add work: a 100 Hz loop measured here at p99 9.4 ms
saw 23.8 ms in flight at load 16-20). No margin is asked on the stale limit, so that a 20 Hz card
still flies on a shared machine (p99 up to 29 ms measured at load 17).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from coaxgcs.contract.profiles import AutopilotProfile
from coaxgcs.session.vehicle_clock import VehicleClock
from controller.types import AttitudeController, Measurement

if TYPE_CHECKING:
    from coaxgcs.session.offboard import RateController

#: How much longer than the measured p99 the budget must be.
MARGIN = 2.0
#: How long the measurement waits for the link thread to finish a pass under way (s).
DRAIN_TIMEOUT_S = 5.0
#: Samples a measurement goes on for (within ``MAX_DURATION_S``): with 200, the p99 rests on
#: the three oldest; from a one-second measurement at 100 Hz (70 to 100 samples on a loaded
#: machine) it is the second oldest, so one scheduler hiccup decided a preflight.
MIN_SAMPLES = 200
#: The longest a measurement goes on collecting ``MIN_SAMPLES`` (s): a vehicle whose telemetry
#: is slower is judged on what came.
MAX_DURATION_S = 3.0


@dataclass(frozen=True)
class LoopTiming:
    """A sample's age on the vehicle clock when its control step is done, over the samples."""

    samples: int
    p50_s: float
    p99_s: float
    max_s: float
    work_p99_s: float  # the control step alone
    #: Why the measurement did not finish ("" when it did): its figures are then not known.
    unfinished: str = ""

    @staticmethod
    def not_finished(reason: str) -> LoopTiming:
        """A measurement that did not finish, for ``reason``: :func:`judge` refuses it."""
        nan = float("nan")
        return LoopTiming(0, nan, nan, nan, nan, unfinished=reason)

    @staticmethod
    def of(ages_s: list[float], work_s: list[float]) -> LoopTiming:
        """The figures of measured ages and step times (both non-empty)."""
        a, w = np.asarray(ages_s), np.asarray(work_s)
        return LoopTiming(
            samples=len(a),
            p50_s=float(np.percentile(a, 50)),
            p99_s=float(np.percentile(a, 99)),
            max_s=float(a.max()),
            work_p99_s=float(np.percentile(w, 99)),
        )


class LoopTimingProbe:
    """The measurement in two halves: :meth:`begin` sets ``controller`` stepping on ``link``'s
    thread (returns at once), :meth:`finish` waits out the rest and gives the figures.

    Begun when the session starts, the measurement runs while the checks before it do (the
    message rates alone take two seconds of telemetry): the preflight is shorter by its length,
    and it is taken under the load of those checks, not less. ``link`` is a
    :class:`~coaxgcs.link.runner.LinkRunner`.
    """

    def __init__(
        self,
        link: Any,
        controller: AttitudeController | RateController,
        duration_s: float = 1.0,
        min_samples: int = MIN_SAMPLES,
        max_duration_s: float = MAX_DURATION_S,
    ) -> None:
        self.link = link
        self.controller = controller
        self.duration_s = duration_s
        self.min_samples = min_samples
        self.max_duration_s = max_duration_s
        self._clock = VehicleClock()
        self._newest: list[float] = []
        self._ages: list[float] = []
        self._work: list[float] = []
        self._started_s: float | None = None
        self._attached = False

    def _on_message(self, msg: Any, _ns: int) -> None:
        if msg.get_type() == "ATTITUDE":
            self._clock.observe(msg.time_boot_ms / 1000.0, self.link.message_read_s)
            self._newest[:] = [msg.time_boot_ms / 1000.0]

    def _on_pass(self, _now: float) -> None:
        if not self._newest:
            return
        vehicle_s = self._newest.pop()
        start = time.monotonic()
        self.controller.step(Measurement(_ZEROS, _ZEROS), _REF)
        done = time.monotonic()
        self._work.append(done - start)
        self._ages.append(self._clock.age(vehicle_s, done))

    def begin(self) -> None:
        """Start stepping the controller on the link thread (once; later calls do nothing)."""
        if self._started_s is not None:
            return
        self.controller.reset(np.zeros(6))
        self._started_s = time.monotonic()
        self.link.add_listener(self._on_message)
        self.link.add_pass_listener(self._on_pass)
        self._attached = True

    def close(self) -> None:
        """Stop stepping (idempotent); the figures are then not read."""
        if self._attached:
            self._attached = False
            self.link.remove_listener(self._on_message)
            self.link.remove_pass_listener(self._on_pass)

    def finish(self) -> LoopTiming | None:
        """Block until ``duration_s`` since :meth:`begin` (begun now if it was not), and on until
        ``min_samples`` were timed or ``max_duration_s`` passed; the figures, or None when no
        ATTITUDE came."""
        self.begin()
        assert self._started_s is not None
        try:
            threading.Event().wait(max(0.0, self._started_s + self.duration_s - time.monotonic()))
            # len() of a list the link thread appends to is atomic; the lists are read only
            # after the drain below.
            while (
                len(self._ages) < self.min_samples
                and time.monotonic() - self._started_s < self.max_duration_s
            ):
                threading.Event().wait(0.05)
        finally:
            self.close()
        # A pass under way when the listeners went may still step once: the link thread's next
        # turn at its inbox comes after that pass.
        drained = threading.Event()
        self.link.call_soon(lambda _now: drained.set())
        if not drained.wait(DRAIN_TIMEOUT_S):
            # The link thread may still be appending: its lists are not read while it might.
            return LoopTiming.not_finished(
                f"loop timing did not finish: the link thread did not come back within "
                f"{DRAIN_TIMEOUT_S:.0f} s"
            )
        return LoopTiming.of(self._ages, self._work) if self._ages else None


_ZEROS = np.zeros(3)
_REF = np.array([0.05, 0.0, 0.0])


def measure_on_link(
    link: Any,
    controller: AttitudeController | RateController,
    duration_s: float = 1.0,
    min_samples: int = MIN_SAMPLES,
    max_duration_s: float = MAX_DURATION_S,
) -> LoopTiming | None:
    """Time ``controller`` on ``link``'s thread for ``duration_s``, and on until ``min_samples``
    were timed or ``max_duration_s`` passed (blocks the caller that long); None when no
    ATTITUDE came. ``link`` is a :class:`~coaxgcs.link.runner.LinkRunner`."""
    return LoopTimingProbe(link, controller, duration_s, min_samples, max_duration_s).finish()


class LoopTimingCheck:
    """The ``loop_timing`` preflight check, begun when the session starts and judged when its
    turn comes (after ``parameters_verified``: the judgement needs the off-board timeout).

    ``make_probe()`` builds the probe (a controller of the check's own; None when there is
    nothing to time); ``judge(probe)`` reads the timeout, finishes the probe (or says why there
    is none) and gives ``(ok, detail)``. A
    :class:`~coaxgcs.session.runner.FlightRunner` calls :meth:`begin` at the session's start
    and :meth:`close` at its end; called without :meth:`begin`, it measures from then on.
    """

    def __init__(
        self,
        make_probe: Callable[[], LoopTimingProbe | None],
        judge: Callable[[LoopTimingProbe | None], tuple[bool, str]],
    ) -> None:
        self._make_probe = make_probe
        self._judge = judge
        self._probe: LoopTimingProbe | None = None
        self._begun = False

    def begin(self) -> None:
        """Build the probe and start it (once)."""
        if not self._begun:
            self._begun = True
            self._probe = self._make_probe()
            if self._probe is not None:
                self._probe.begin()

    def __call__(self) -> tuple[bool, str]:
        self.begin()
        try:
            return self._judge(self._probe)
        finally:
            self.close()

    def close(self) -> None:
        """Stop the probe if it still runs (a preflight that failed before its turn)."""
        if self._probe is not None:
            self._probe.close()


def offboard_timeout(
    profile: AutopilotProfile, read: Callable[[str], float | None]
) -> tuple[float | None, str]:
    """The vehicle's off-board timeout in seconds (None when it lacks the parameter) and the
    parameter's name, by ``profile``'s failsafe parameter; ``read(name)`` gives a parameter's
    value as the vehicle reports it (None: unknown)."""
    fs = profile.failsafe
    value = read(fs.name)
    return (None if value is None else fs.timeout_s({fs.name: value})), fs.name


def judge(
    timing: LoopTiming,
    period_s: float,
    stale_after_s: float,
    timeout_s: float,
    timeout_name: str = "FS_OFFB_TO_MS",
) -> tuple[bool, str]:
    """``(ok, detail)`` for a loop of ``period_s`` and stale limit ``stale_after_s`` against the
    vehicle's off-board timeout ``timeout_s`` (its parameter ``timeout_name``)."""
    if timing.unfinished:
        return False, timing.unfinished
    p99_ms = timing.p99_s * 1e3
    needed_s = period_s + MARGIN * timing.p99_s
    text = (
        f"loop p99 {p99_ms:.1f} ms (max {timing.max_s * 1e3:.1f} ms, step p99 "
        f"{timing.work_p99_s * 1e3:.1f} ms, {timing.samples} samples under the current load)"
    )
    if timing.p99_s > stale_after_s:
        return False, (
            f"{text}: p99 is longer than the stale limit "
            f"{stale_after_s * 1e3:.0f} ms: commands would be held back routinely; lighten the "
            "machine's load or fly a longer control period"
        )
    if needed_s > timeout_s:
        return False, (
            f"{text}: period {period_s * 1e3:.0f} ms + {MARGIN:g} x p99 = "
            f"{needed_s * 1e3:.0f} ms does not fit the vehicle's off-board timeout "
            f"{timeout_name} {timeout_s * 1e3:.0f} ms"
        )
    return True, (
        f"{text}; needs {needed_s * 1e3:.0f} ms of {timeout_name} {timeout_s * 1e3:.0f} ms"
    )
