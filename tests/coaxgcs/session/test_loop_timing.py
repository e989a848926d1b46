"""Preflight's loop-timing check: the off-board loop's own timing against FS_OFFB_TO_MS."""

from __future__ import annotations

import time
from typing import Any

import pytest

from coaxgcs.config import load_airframe, load_controller
from coaxgcs.link.runner import LinkRunner
from coaxgcs.session import loop_timing
from coaxgcs.session.loop_timing import LoopTiming, judge, measure_on_link
from coaxgcs.session.offboard import offboard_controller
from coaxgcs.sitl.launcher import SitlProcess

AIRFRAME = load_airframe()
CFG = load_controller()


def _timing(p99_ms: float) -> LoopTiming:
    return LoopTiming(100, p99_ms / 2e3, p99_ms / 1e3, p99_ms / 1e3, 0.0003)


def test_judge_refuses_when_period_plus_twice_p99_exceeds_the_timeout() -> None:
    ok, detail = judge(_timing(8.0), 0.05, 0.05, 0.3)
    assert ok and "loop p99 8.0 ms" in detail and "needs 66 ms of FS_OFFB_TO_MS 300" in detail
    ok, detail = judge(_timing(20.0), 0.05, 0.05, 0.08)
    assert not ok
    assert "loop p99 20.0 ms" in detail and "50 ms + 2 x p99 = 90 ms does not fit" in detail
    assert "FS_OFFB_TO_MS 80 ms" in detail
    ok, detail = judge(_timing(60.0), 0.05, 0.05, 5.0)  # a long timeout hides no stale commands
    assert not ok and "p99 is longer than the stale limit 50 ms" in detail
    assert judge(_timing(45.0), 0.05, 0.05, 5.0)[0]


class CountingController:
    """The real controller, its steps counted."""

    name = "counting"

    def __init__(self) -> None:
        self._inner = offboard_controller(AIRFRAME, CFG)
        self.sample_time_s = self._inner.sample_time_s
        self.steps = 0

    def reset(self, x0: Any) -> None:
        self._inner.reset(x0)

    def step(self, m: Any, ref: Any) -> Any:
        self.steps += 1
        return self._inner.step(m, ref)


class SlowController(CountingController):
    """The real controller, each step 60 ms longer (a machine too loaded to fly)."""

    name = "slow"

    def step(self, m: Any, ref: Any) -> Any:
        time.sleep(0.06)
        return super().step(m, ref)


@pytest.mark.e2e
def test_a_loop_too_slow_for_the_timeout_is_refused_with_its_measured_p99() -> None:
    with (
        SitlProcess("udpin:127.0.0.1:0", speedup=1.0) as sitl,
        LinkRunner(sitl.gcs_link) as link,
    ):
        link.wait_for_vehicle(10.0)
        started = time.monotonic()
        fast = measure_on_link(link, offboard_controller(AIRFRAME, CFG), duration_s=0.5)
        elapsed = time.monotonic() - started
        slow_ctrl = SlowController()
        slow = measure_on_link(link, slow_ctrl, duration_s=0.5)
        assert (link.listener_count, link.link_up) == (0, True)  # its listeners are gone
    assert fast is not None and slow is not None
    # A p99 on enough samples to mean one: past duration_s the measurement goes on until
    # MIN_SAMPLES were timed (or MAX_DURATION_S passed); 0.5 s at 100 Hz gives only ~50.
    assert fast.samples >= loop_timing.MIN_SAMPLES or elapsed >= loop_timing.MAX_DURATION_S
    # On the link thread, on the vehicle's clock: at least the 60 ms of each step, never less.
    assert slow.work_p99_s >= 0.06 and slow.p99_s >= 0.06 and slow.samples == slow_ctrl.steps
    # Nothing comparing the two: at load 15 the real controller's p99 can pass the slow one's.
    ok, detail = judge(slow, 0.05, 0.05, 0.3)
    assert not ok and f"loop p99 {slow.p99_s * 1e3:.1f} ms" in detail


@pytest.mark.e2e
def test_a_check_begun_at_the_session_start_is_judged_on_what_it_measured_meanwhile() -> None:
    """The runner begins ``loop_timing`` when the session starts: by its turn (after the two
    seconds of the message-rate check) its samples are in, and judging it measures no longer.
    An unasked check's probe stops at close()."""
    with (
        SitlProcess("udpin:127.0.0.1:0", speedup=1.0) as sitl,
        LinkRunner(sitl.gcs_link) as link,
    ):
        link.wait_for_vehicle(10.0)
        ctrl = CountingController()
        judged: list[LoopTiming | None] = []

        def judge_probe(probe: loop_timing.LoopTimingProbe | None) -> tuple[bool, str]:
            assert probe is not None
            judged.append(probe.finish())
            return True, "judged"

        check = loop_timing.LoopTimingCheck(
            lambda: loop_timing.LoopTimingProbe(link, ctrl), judge_probe
        )
        check.begin()
        deadline = time.monotonic() + 30.0  # a bound on a test gone wrong, not the judgement
        while ctrl.steps < loop_timing.MIN_SAMPLES and time.monotonic() < deadline:
            time.sleep(0.05)
        before = ctrl.steps
        assert before >= loop_timing.MIN_SAMPLES
        assert check() == (True, "judged")
        timing = judged[0]
        assert timing is not None and timing.samples >= before
        assert link.listener_count == 0  # the probe's listeners went with the judgement
        after = ctrl.steps
        unasked = loop_timing.LoopTimingCheck(
            lambda: loop_timing.LoopTimingProbe(link, CountingController()), judge_probe
        )
        unasked.begin()
        assert link.listener_count == 1
        unasked.close()
        assert link.listener_count == 0
    assert ctrl.steps == after  # nothing stepped it once judged


@pytest.mark.parametrize(
    ("profile_name", "params", "timeout_s", "name"),
    [
        ("coaxgcs", {"FS_OFFB_TO_MS": 300.0, "GUID_TIMEOUT": 9.0}, 0.3, "FS_OFFB_TO_MS"),
        ("ardupilot", {"FS_OFFB_TO_MS": 300.0, "GUID_TIMEOUT": 3.0}, 3.0, "GUID_TIMEOUT"),
        ("px4", {"FS_OFFB_TO_MS": 300.0, "COM_OF_LOSS_T": 1.0}, 1.0, "COM_OF_LOSS_T"),
    ],
)
def test_the_timeout_is_the_autopilot_profiles_failsafe_parameter(
    profile_name: str, params: dict[str, float], timeout_s: float, name: str
) -> None:
    from coaxgcs.contract.profiles import profile_named
    from coaxgcs.session.loop_timing import offboard_timeout

    asked: list[str] = []

    def read(n: str) -> float | None:
        asked.append(n)
        return params.get(n)

    got_s, got_name = offboard_timeout(profile_named(profile_name), read)
    assert (got_s, got_name) == (pytest.approx(timeout_s), name) and asked == [name]
    assert got_s is not None
    ok, detail = judge(_timing(8.0), 0.05, 0.05, got_s, got_name)
    assert ok and f"of {name} {timeout_s * 1e3:.0f} ms" in detail
    # A loop that needs more than the timeout is refused naming the vehicle's parameter.
    ok, detail = judge(_timing(8.0), 0.05, 0.05, 0.06, got_name)
    assert not ok and f"off-board timeout {name} 60 ms" in detail


def test_a_vehicle_without_the_failsafe_parameter_gives_no_timeout() -> None:
    from coaxgcs.contract.profiles import profile_named
    from coaxgcs.session.loop_timing import offboard_timeout

    assert offboard_timeout(profile_named("px4"), {"FS_OFFB_TO_MS": 300.0}.get) == (
        None,
        "COM_OF_LOSS_T",
    )


def test_an_unfinished_loop_timing_measurement_is_refused_with_that_reason(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(loop_timing, "DRAIN_TIMEOUT_S", 0.01)
    link = LinkRunner("udpin:127.0.0.1:14999")  # never started: its thread never comes back
    # No sample ever comes: no wait for them (max_duration_s 0), only the drain's.
    ctrl = offboard_controller(AIRFRAME, CFG)
    timing = loop_timing.measure_on_link(link, ctrl, 0.0, max_duration_s=0.0)
    assert timing is not None and timing.unfinished.startswith("loop timing did not finish")
    ok, detail = loop_timing.judge(timing, 0.05, 0.05, 0.3)
    assert not ok and detail == timing.unfinished
