"""One flight test end to end: recorder, link, controller, session, runner (``fly`` and ``demo``).

:func:`fly` builds every object from configuration, passes them in, and tears them down in
order (session over, link closed, log closed), so the log is valid even after an abort.
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from coaxgcs import __version__
from coaxgcs.errors import FlightTestError
from coaxgcs.link.runner import LinkRunner
from coaxgcs.session.card import Mode, StepCard, load_card
from coaxgcs.session.loop_timing import LoopTimingCheck, LoopTimingProbe
from coaxgcs.session.machine import STREAMS, Session, SessionTiming
from coaxgcs.session.results import FlightResult
from coaxgcs.session.runner import FlightRunner, RunObserver
from controller.params import Airframe, ControllerConfig

if TYPE_CHECKING:
    from coaxgcs.contract.profiles import AutopilotProfile
    from coaxgcs.recorder.writer import Recorder


@dataclass(frozen=True)
class FlightSetup:
    """Everything a flight needs besides the link."""

    card: StepCard
    card_path: Path
    airframe: Airframe
    controller: ControllerConfig
    log_path: Path | None = None
    signing_key: bytes | None = None
    sitl: bool = False
    timing: SessionTiming = dataclasses.field(default_factory=SessionTiming)
    #: ``--autopilot``: the profile to fly by (None: from the vehicle's HEARTBEAT).
    autopilot: str | None = None


def load_setup(
    card_path: Path,
    *,
    mode: Mode | None = None,
    airframe_path: Path | None = None,
    controller_path: Path | None = None,
    log_path: Path | None = None,
    signing_key_path: Path | None = None,
    sitl: bool = False,
    autopilot: str | None = None,
) -> FlightSetup:
    """Read and validate every file before anything connects."""
    from coaxgcs.config import load_airframe, load_controller
    from coaxgcs.contract.profiles import profile_named
    from coaxgcs.link.signing import load_key

    if autopilot is not None:
        profile_named(autopilot)  # a wrong name is refused before anything connects

    card = load_card(card_path)
    if mode is not None and mode != card.mode:
        card = dataclasses.replace(card, mode=mode)
    airframe = load_airframe(airframe_path) if airframe_path else load_airframe()
    controller = load_controller(controller_path) if controller_path else load_controller()
    key = load_key(signing_key_path) if signing_key_path is not None else None
    return FlightSetup(
        card, card_path, airframe, controller, log_path, key, sitl, autopilot=autopilot
    )


def fly(
    connect: str,
    setup: FlightSetup,
    *,
    on_status: Callable[[str], None] | None = None,
    vehicle_timeout_s: float = 15.0,
    controller_factory: Callable[[Airframe, ControllerConfig], object] | None = None,
) -> FlightResult:
    """Connect, run the card, return its result (the log is closed when this returns)."""
    from coaxgcs.link.protocol import DEFAULT_INTERVALS_HZ, LinkConfig
    from coaxgcs.recorder.tap import record_link
    from coaxgcs.recorder.writer import Recorder

    card = setup.card
    intervals = dict(DEFAULT_INTERVALS_HZ)
    intervals.update({name: card.telemetry_rate_hz for name in STREAMS})
    link_cfg = LinkConfig(intervals_hz=intervals)
    recorder = Recorder(setup.log_path) if setup.log_path is not None else None
    try:
        if recorder is not None:
            write_card_metadata(
                recorder, setup.card, setup.card_path, setup.airframe, setup.controller
            )
        link = LinkRunner(connect, link_config=link_cfg, signing_key=setup.signing_key)
        if recorder is not None:
            record_link(link, recorder, sitl="true" if setup.sitl else "unknown")
        with link:
            link.wait_for_vehicle(vehicle_timeout_s)
            runner = assemble_runner(
                link, card, setup.airframe, setup.controller, recorder=recorder,
                timing=setup.timing, on_status=on_status, controller_factory=controller_factory,
                autopilot=setup.autopilot,
            )  # fmt: skip
            result = runner.run()
            time.sleep(0.2)  # the last commands and acks reach the log
        return result
    finally:
        if recorder is not None:
            recorder.close()


def assemble_runner(
    link: LinkRunner,
    card: StepCard,
    airframe: Airframe,
    controller: ControllerConfig,
    *,
    recorder: Recorder | None = None,
    timing: SessionTiming | None = None,
    on_status: Callable[[str], None] | None = None,
    controller_factory: Callable[[Airframe, ControllerConfig], object] | None = None,
    observers: tuple[RunObserver, ...] = (),
    autopilot: str | None = None,
) -> FlightRunner:
    """One card run over ``link``, ready to :meth:`~FlightRunner.run`: the off-board loop (for
    an off-board card), the preflight checks that need I/O, the session and the runner, with
    ``observers`` attached. ``fly``/``demo`` and the console build their card runs here.

    The autopilot profile (``autopilot``, else the vehicle's HEARTBEAT) decides what the
    session's modes, checks and setpoints mean (:mod:`coaxgcs.session.autopilot_vehicle`)."""
    from coaxgcs.contract.profiles import Autopilot, select_profile
    from coaxgcs.session.autopilot_vehicle import vehicle_adapter
    from coaxgcs.session.offboard import (
        offboard_controller,
        offboard_loop,
        rate_offboard_controller,
    )

    found = link.vehicle
    profile = select_profile(found.autopilot if found is not None else None, autopilot)
    loop = None
    period = controller.sample_time_s
    if card.mode == "offboard":
        # ArduPilot takes body rates, not torques: the rate ESO + MPC on the profile's rate
        # response, its commands guarded to the response's rate limits (issue 12 item 3).
        rates = profile.rate_response if profile.autopilot is Autopilot.ARDUPILOT else None
        if controller_factory is not None:
            ctrl = controller_factory(airframe, controller)
        elif rates is not None:
            ctrl = rate_offboard_controller(rates, controller)
        else:
            ctrl = offboard_controller(airframe, controller)
        loop = offboard_loop(
            ctrl,  # type: ignore[arg-type]
            airframe,
            telemetry_period_s=1.0 / card.telemetry_rate_hz,
            clock=time.monotonic,
            rate_response=rates,
            clock_drift=profile.vehicle_clock_drift,
        )
        period = loop.period_s
    timing = timing or SessionTiming()
    if profile.autopilot is not Autopilot.ARDUPILOT:  # PX4 is refused by these, as before
        check_fns = io_checks(link, card, airframe, controller, period, profile)
    else:
        from coaxgcs.session.autopilot_checks import ardupilot_checks, ardupilot_timing

        check_fns = ardupilot_checks(link, card, controller, profile)
        timing = ardupilot_timing(timing)
    adapter = vehicle_adapter(
        profile,
        takeoff_altitude_m=card.takeoff_altitude_m,
        reference_period_s=1.0 / card.reference_rate_hz,
        mav_type=found.mav_type if found is not None else 0,
    )
    session = Session(card, timing)
    runner = FlightRunner(
        link, session, airframe, loop=loop, recorder=recorder, checks=check_fns,
        on_status=on_status, vehicle=adapter, clock_drift=profile.vehicle_clock_drift,
    )  # fmt: skip
    for observer in observers:
        runner.add_observer(observer)
    return runner


def write_card_metadata(
    recorder: Recorder,
    card: StepCard,
    card_path: Path | str,
    airframe: Airframe,
    controller: ControllerConfig,
) -> None:
    """The card's and the controller's metadata records of a card's log (``fly`` and the
    console alike)."""
    from replay.schema import META_CARD, META_CONTROLLER_CONFIG

    recorder.add_metadata(META_CARD, card_metadata(card, card_path))
    recorder.add_metadata(
        META_CONTROLLER_CONFIG,
        {
            "config": json.dumps(dataclasses.asdict(controller)),
            "airframe": json.dumps(dataclasses.asdict(airframe)),
            "software_version": __version__,
        },
    )


def io_checks(
    link: LinkRunner,
    card: StepCard,
    airframe: Airframe,
    controller: ControllerConfig,
    period_s: float,
    profile: AutopilotProfile | None = None,
) -> dict[str, Callable[[], tuple[bool, str]]]:
    """The preflight checks that need I/O, by :class:`~coaxgcs.session.events.RunCheck` name,
    for a :class:`FlightRunner`: the vehicle's parameters against ``airframe`` and the control
    period ``period_s``, the card's disturbance set, and (on-board) the controller's gains
    uploaded, verified and switched to in one step; ``loop_timing`` against ``profile``'s
    off-board timeout (default: by the vehicle's HEARTBEAT)."""
    from coaxgcs.params.gains import upload_gains
    from coaxgcs.session import checks

    def gains() -> tuple[bool, str]:
        report = upload_gains(link, controller, airframe)
        return bool(report.ok), str(report.summary())

    from coaxgcs.session.offboard import offboard_controller

    loop_timing = LoopTimingCheck(
        lambda: LoopTimingProbe(link, offboard_controller(airframe, controller)),
        lambda probe: check_loop_timing(link, card, airframe, controller, profile, probe),
    )
    return {
        "parameters_verified": lambda: checks.verify_parameters(link, airframe, card, period_s),
        "loop_timing": loop_timing,
        "disturbance_set": lambda: checks.set_disturbance(link, card.disturbance),
        "gains_uploaded": gains,
    }


def check_loop_timing(
    link: LinkRunner,
    card: StepCard,
    airframe: Airframe,
    controller: ControllerConfig,
    profile: AutopilotProfile | None = None,
    probe: LoopTimingProbe | None = None,
) -> tuple[bool, str]:
    """The ``loop_timing`` preflight check (:mod:`coaxgcs.session.loop_timing`): a controller of
    its own (the flight's stays untouched) timed on the link thread for about two seconds, by
    ``probe`` when one was begun earlier, against the vehicle's off-board timeout, the failsafe
    parameter of ``profile`` (default: by the vehicle's HEARTBEAT)."""
    from coaxgcs.contract.profiles import select_profile
    from coaxgcs.session import loop_timing
    from coaxgcs.session.offboard import default_stale_after_s, offboard_controller

    if profile is None:
        found = link.vehicle
        profile = select_profile(found.autopilot if found is not None else None)

    def read(name: str) -> float | None:
        known = link.params.values.get(name) if link.params is not None else None
        return float(known.value if known is not None else link.read_param(name).value)

    timeout_s, timeout_name = loop_timing.offboard_timeout(profile, read)
    if timeout_s is None:
        return False, f"{timeout_name} unknown: the vehicle's off-board timeout is needed"
    if probe is None:
        probe = LoopTimingProbe(link, offboard_controller(airframe, controller))
    timing = probe.finish()
    if timing is None:
        return False, "no ATTITUDE to time the loop on"
    # The flight's loop holds back a command from a sample older than its stale limit.
    period = float(probe.controller.sample_time_s)
    stale_s = default_stale_after_s(period)
    return loop_timing.judge(timing, period, stale_s, timeout_s, timeout_name)


def card_metadata(card: StepCard, card_path: Path | str) -> dict[str, str]:
    """The ``META_CARD`` metadata record of a flight log: what replay and a reader need.

    The card's name, path, mode, rates (``repr`` of the float, so they read back exactly),
    settle time and disturbance kind, the whole validated card as JSON (``card_json``) and the
    card file's text as written (``card_toml``; empty when it can no longer be read). ``coaxgcs
    fly``/``demo`` and the console write the same record through this function.
    """
    try:
        text = Path(card_path).read_text()
    except OSError:
        text = ""
    return {
        "name": card.name,
        "path": str(card_path),
        "mode": card.mode,
        "reference_rate_hz": repr(card.reference_rate_hz),
        "telemetry_rate_hz": repr(card.telemetry_rate_hz),
        "settle_s": repr(card.settle_s),
        "disturbance": card.disturbance.kind,
        "card_json": json.dumps(dataclasses.asdict(card)),
        "card_toml": text,
    }


def raise_on_abort(result: FlightResult) -> None:
    """The CLI's exit rule: anything but a completed card is a :class:`FlightTestError`."""
    if result.outcome != "completed":
        raise FlightTestError(f"{result.outcome}: {result.reason}")
