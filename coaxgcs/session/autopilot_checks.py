"""The preflight checks that need I/O, on ArduPilot (the session names them; this says what
they mean there), and the session timing a flying autopilot needs.

- ``parameters_verified``: SET_ATTITUDE_TARGET thrust is read as a climb rate (GUID_OPTIONS
  bit 3 clear), so 0.5 holds altitude; GUID_TIMEOUT, the vehicle's own setpoint failsafe, is
  read back and named.
- ``gains_uploaded`` (on-board cards): ArduPilot flies its own attitude controller (ATC_*);
  nothing of this project's controller is uploaded, and the check says so.
- ``loop_timing`` (off-board cards): the rate-level off-board loop (the rate ESO + MPC of the
  flight's controller configuration, on the profile's rate response) timed on the link, judged
  against GUID_TIMEOUT, the vehicle's own setpoint failsafe (on expiry ArduCopter levels the
  attitude and holds its climb rate at zero), as :mod:`coaxgcs.session.loop_timing` judges it
  against this SITL's ``FS_OFFB_TO_MS``. Without a controller configuration (or a rate response
  in the profile) an off-board card is refused here, before anything is armed.
- ``disturbance_set``: ArduPilot takes no injected disturbance over MAVLink: refused.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import TYPE_CHECKING

from coaxgcs.contract.profiles import (
    ARDUPILOT,
    ARDUPILOT_GUID_OPTIONS_THRUST_BIT,
    ardupilot_thrust_is_climb_rate,
)
from coaxgcs.session import loop_timing
from coaxgcs.session.loop_timing import LoopTimingCheck, LoopTimingProbe
from coaxgcs.session.machine import SessionTiming
from coaxgcs.session.offboard import RateController, default_stale_after_s, rate_offboard_controller
from controller.model import FloatArray
from controller.rate_eso_mpc import RateControlOutput
from controller.rate_model import RateLoopPlant, RateResponse
from controller.types import Measurement

if TYPE_CHECKING:
    from coaxgcs.contract.profiles import AutopilotProfile
    from coaxgcs.link.runner import LinkRunner
    from coaxgcs.session.card import StepCard
    from controller.params import ControllerConfig

#: Arming, then the climb to the take-off altitude, counts as "arming" for the session (s).
ARDUPILOT_READY_TIMEOUT_S = 60.0
#: LAND from the take-off altitude, touchdown and the vehicle's own disarm (s).
ARDUPILOT_SAFING_GIVE_UP_S = 120.0
#: The longest GUID_TIMEOUT an off-board card at rate level flies with (s). ArduCopter keeps
#: acting on the last body rate until the timeout, then levels: with its default 3 s a held
#: 0.37 rad/s pitch rate (the loop's commands held back as stale on a loaded machine) turned
#: the SITL's coax 15 deg in 0.5 s. 0.5 s bounds a held 0.3 rad/s (what the loop commands in
#: a 10 deg step) to under 10 deg before the vehicle levels itself.
RATE_LEVEL_MAX_TIMEOUT_S = 0.5


def ardupilot_timing(timing: SessionTiming) -> SessionTiming:
    """``timing`` with room for ArduPilot's take-off (arming) and its LAND (safing)."""
    return dataclasses.replace(
        timing,
        arm_timeout_s=max(timing.arm_timeout_s, ARDUPILOT_READY_TIMEOUT_S),
        safing_give_up_s=max(timing.safing_give_up_s, ARDUPILOT_SAFING_GIVE_UP_S),
    )


def _param(link: LinkRunner, name: str) -> float | None:
    known = link.params.values.get(name) if link.params is not None else None
    if known is not None:
        return float(known.value)
    return float(link.read_param(name).value)


def check_guided_parameters(link: LinkRunner, control_period_s: float = 0.02) -> tuple[bool, str]:
    """GUID_OPTIONS makes thrust a climb rate; GUID_TIMEOUT exists and leaves room for the
    setpoint period ``control_period_s`` (the card's reference period on-board, the
    controller's period off-board)."""
    options = _param(link, "GUID_OPTIONS")
    timeout = _param(link, "GUID_TIMEOUT")
    params = {"GUID_OPTIONS": options or 0.0}
    if options is None or not ardupilot_thrust_is_climb_rate(params):
        return False, (
            f"GUID_OPTIONS = {options}: bit {ARDUPILOT_GUID_OPTIONS_THRUST_BIT} set makes "
            "SET_ATTITUDE_TARGET thrust a thrust; expected it clear (thrust as climb rate)"
        )
    if timeout is None:
        return False, "GUID_TIMEOUT missing"
    problem = ARDUPILOT.failsafe_problem({"GUID_TIMEOUT": timeout}, control_period_s)
    if problem is not None:
        return False, problem
    return True, (
        f"GUID_OPTIONS = {options:g} (thrust is a climb rate, 0.5 holds), "
        f"GUID_TIMEOUT = {timeout:g} s (the vehicle's setpoint failsafe)"
    )


class ClosedOnItsModel:
    """A rate controller stepped on a simulated vehicle of its own rate response, for timing.

    :func:`~coaxgcs.session.loop_timing.measure_on_link` feeds a controller a still, level
    measurement and a small roll reference: a loop that never sees its commands act. The rate
    ESO then takes the missing motion for a growing disturbance until Problem (10) is
    infeasible and the solver runs to its iteration limit (p99 40 ms, max 257 ms per step
    measured, against 4 ms median when solved): the measure would time a failure the flight
    does not have. Closed on its model (the plant's RK4 adds about 0.2 ms), the controller does
    the work it does in flight."""

    def __init__(self, controller: RateController, response: RateResponse) -> None:
        self.controller = controller
        self.response = response
        self.name = controller.name
        self.sample_time_s = controller.sample_time_s
        self._plant = RateLoopPlant(response, self.sample_time_s)

    def reset(self, x0: FloatArray) -> None:
        """Start the controller and the simulated vehicle at ``x0``."""
        self.controller.reset(x0)
        self._plant = RateLoopPlant(self.response, self.sample_time_s, x0)

    def step(self, measurement: Measurement, reference_rad: FloatArray) -> RateControlOutput:
        """One step on the simulated vehicle's state (``measurement`` is the timer's, unused)."""
        x = self._plant.x
        out = self.controller.step(Measurement(x[:3].copy(), x[3:].copy()), reference_rad)
        self._plant.step(out.rate_cmd_rad_s)
        return out


def rate_loop_probe(
    link: LinkRunner, controller: ControllerConfig, profile: AutopilotProfile = ARDUPILOT
) -> LoopTimingProbe | None:
    """The rate-level loop's timing probe: a rate ESO + MPC of its own closed on ``profile``'s
    rate response; None when the profile has none."""
    response = profile.rate_response
    if response is None:
        return None
    ctrl = rate_offboard_controller(response, controller)
    return LoopTimingProbe(link, ClosedOnItsModel(ctrl, response))


def check_rate_loop_timing(
    link: LinkRunner,
    controller: ControllerConfig,
    profile: AutopilotProfile = ARDUPILOT,
    probe: LoopTimingProbe | None = None,
) -> tuple[bool, str]:
    """``loop_timing`` at rate level: a rate ESO + MPC of its own (the flight's stays
    untouched) timed on the link thread (by ``probe`` when one was begun earlier), judged
    against the vehicle's setpoint failsafe (``profile.failsafe``: GUID_TIMEOUT) and the loop's
    stale limit."""
    if probe is None:
        probe = rate_loop_probe(link, controller, profile)
    if probe is None:
        return False, f"{profile.autopilot}: its profile has no rate response for the loop"
    timeout_s, timeout_name = loop_timing.offboard_timeout(profile, lambda n: _param(link, n))
    if timeout_s is None:
        return False, f"{timeout_name} unknown: the vehicle's setpoint timeout is needed"
    if timeout_s > RATE_LEVEL_MAX_TIMEOUT_S:
        return False, (
            f"{timeout_name} = {timeout_s:g} s: at rate level the vehicle holds the last body "
            f"rate that long when commands stop; expected at most {RATE_LEVEL_MAX_TIMEOUT_S:g} s"
        )
    timing = probe.finish()
    if timing is None:
        return False, "no ATTITUDE to time the loop on"
    period = float(probe.controller.sample_time_s)
    stale_s = default_stale_after_s(period)
    return loop_timing.judge(timing, period, stale_s, timeout_s, timeout_name)


def ardupilot_checks(
    link: LinkRunner,
    card: StepCard,
    controller: ControllerConfig | None = None,
    profile: AutopilotProfile = ARDUPILOT,
) -> dict[str, Callable[[], tuple[bool, str]]]:
    """The I/O checks of a card on ArduPilot, by RunCheck name (module docstring); an
    off-board card's loop timing needs the flight's ``controller`` configuration."""
    if card.mode == "offboard" and controller is not None:
        period = float(controller.sample_time_s)
    else:
        period = 1.0 / card.reference_rate_hz

    def gains() -> tuple[bool, str]:
        return True, "ArduPilot flies its own attitude controller (ATC_*): nothing uploaded"

    def no_loop_timing() -> tuple[bool, str]:
        return False, "off-board (rate level) on ArduPilot: no controller configuration given"

    loop_timing: Callable[[], tuple[bool, str]] = no_loop_timing
    if controller is not None:
        config = controller
        loop_timing = LoopTimingCheck(
            lambda: rate_loop_probe(link, config, profile),
            lambda probe: check_rate_loop_timing(link, config, profile, probe),
        )

    def disturbance() -> tuple[bool, str]:
        return False, f"ArduPilot takes no injected disturbance ({card.disturbance.kind!r} asked)"

    return {
        "parameters_verified": lambda: check_guided_parameters(link, period),
        "gains_uploaded": gains,
        "loop_timing": loop_timing,
        "disturbance_set": disturbance,
    }
