"""The off-board loop core: an ATTITUDE sample in, a guarded actuator command (or none) out.

Pure apart from the clock it is given (to measure latency and staleness). The runner calls
:meth:`OffboardLoop.on_attitude` for each fresh sample the session hands it and encodes what
comes back as SET_ACTUATOR_CONTROL_TARGET, group 0, ``controls[0..2] = u / torque_limit_Nm``
(README, "MAVLink contract"); the vehicle maps the torques to PWM itself.

Rules:

- the controller runs at its own ``sample_time_s`` on a fixed grid of the vehicle's clock,
  triggered by the first sample at (or half a telemetry period before) each grid instant;
  the samples in between only update the record of what was received;
- stale telemetry stops commands: a sample that is not newer than the last one controlled, or
  older than ``stale_after_s`` (default one control period, at least 20 ms:
  :func:`default_stale_after_s`) *on the vehicle's clock*
  (:class:`~coaxgcs.session.vehicle_clock.VehicleClock`: a sample that waited in a socket
  buffer is old however recently it was read) when it is taken or when its command is ready,
  gives no command; each control instant so skipped counts once in ``stale``.
  An old command is never re-sent: the vehicle's own timeout takes over;
- after a stall only the newest sample is controlled: :meth:`OffboardLoop.observe` each sample
  as it is read, then hand them over; one superseded by a newer sample already observed is
  passed over (the newer one takes the control instant), so a backlog gives one command,
  never a burst;
- a failed solve gives the controller's documented fallback (``ok`` False), logged;
- :func:`guard` is the last check before encoding: a non-finite or out-of-range command is
  never sent.

At rate level (an autopilot that takes body-rate setpoints, ArduPilot: the loop is built with
``rate_limit_rad_s``, its controller a :class:`RateController` such as
:class:`~controller.rate_eso_mpc.RateEsoMpcController`) the same rules hold; the command is a
:class:`RateCommand`, guarded by :func:`guard_rates` (a non-finite rate is never sent, a finite
one is clipped to the profile's rate limits) and encoded by the vehicle adapter as
SET_ATTITUDE_TARGET body rates with the attitude ignored.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from coaxgcs.contract.bounds import mpc_input_bounds
from coaxgcs.session.events import AttitudeSample, FloatArray
from coaxgcs.session.vehicle_clock import VehicleClock
from controller.angles import wrap_pi
from controller.params import Airframe, ControllerConfig, PwmMapping
from controller.rate_eso_mpc import RateControlOutput, RateEsoMpcController, rate_horizon
from controller.rate_model import RateResponse
from controller.types import AttitudeController, ControlOutput, Measurement
from replay.schema import (
    BODY_RATES,
    CYCLE_EXPECTED_PWM_FIELDS,
    CYCLE_EXPECTED_RATE_FIELDS,
    CYCLE_REFERENCE_FIELDS,
    SESSION_AXES,
)

#: Share of the torque limit a command may exceed (solver tolerance) before it is refused
#: rather than clipped.
RANGE_TOLERANCE = 1e-3

#: The least default stale limit (s). One control period alone was 10 ms at 100 Hz: a sample's
#: age on the vehicle clock includes the SITL's and the network's delay as well as ours, and
#: on a 2-core machine at load 7-9 the 100 Hz loop's p99 age was 12 ms, so a tenth of the
#: commands were held back as stale (the vehicle then times out): no safer, only silent. 20 ms
#: is met with room by a quiet machine (the off-board benchmark's 100 Hz p99 was 1.1 ms at load
#: 1.6) and still catches a stall 20 times shorter than the 0.4 s one the fault tests inject.
#: At 20 Hz (the shipped cards) the period, 50 ms, is the limit, as before.
MIN_STALE_AFTER_S = 0.02


def default_stale_after_s(period_s: float) -> float:
    """The stale limit when none is given: one control period (by then the next sample is
    due), but not under :data:`MIN_STALE_AFTER_S`."""
    return max(float(period_s), MIN_STALE_AFTER_S)


def guard(u_Nm: FloatArray, torque_limit_Nm: FloatArray) -> tuple[FloatArray | None, str]:
    """The normalized controls for ``u_Nm``, or None and why they must not be sent."""
    u = np.asarray(u_Nm, dtype=float)
    if u.shape != (3,) or not np.isfinite(u).all():
        return None, f"guard: command not finite ({u.tolist()})"
    c = u / torque_limit_Nm
    if np.max(np.abs(c)) > 1.0 + RANGE_TOLERANCE:
        return None, f"guard: command out of range ({np.round(c, 3).tolist()} of the limit)"
    return np.clip(c, -1.0, 1.0), ""


def guard_rates(
    rates_rad_s: FloatArray, rate_limit_rad_s: FloatArray
) -> tuple[FloatArray | None, str]:
    """The body rates to send for ``rates_rad_s``, clipped to ``±rate_limit_rad_s``, or None and
    why they must not be sent (not three finite numbers). The controller's plan already keeps
    within the limits (its input bounds); the clip is the last word whatever it returned."""
    r = np.asarray(rates_rad_s, dtype=float)
    if r.shape != (3,) or not np.isfinite(r).all():
        return None, f"guard: rate command not finite ({r.tolist()})"
    limit = np.asarray(rate_limit_rad_s, dtype=float)
    return np.clip(r, -limit, limit), ""


def expected_pwm_us(u_Nm: FloatArray, pwm: PwmMapping) -> FloatArray:
    """The airframe's PWM mapping: ``neutral + us_per_Nm * u``, clipped to its range."""
    raw = np.asarray(pwm.neutral_us) + np.asarray(pwm.us_per_Nm) * np.asarray(u_Nm, dtype=float)
    return np.clip(raw, pwm.min_us, pwm.max_us)


@dataclass(frozen=True)
class ActuatorCommand:
    """What goes out as SET_ACTUATOR_CONTROL_TARGET (already through :func:`guard`)."""

    controls: FloatArray  # (3,) normalized torques in [-1, 1]
    u_Nm: FloatArray  # (3,)
    vehicle_time_s: float  # the sample it answers


@dataclass(frozen=True)
class RateCommand:
    """What goes out as SET_ATTITUDE_TARGET body rates (already through :func:`guard_rates`)."""

    rates_rad_s: FloatArray  # (3,) p, q, r, within the profile's rate limits
    vehicle_time_s: float  # the sample it answers


class RateController(Protocol):
    """A discrete controller whose input is the commanded body rate (run once per sample)."""

    name: str
    sample_time_s: float

    def reset(self, x0: FloatArray) -> None:
        """Start again from the state ``x0`` (6,), with zero disturbance estimate."""
        ...

    def step(self, measurement: Measurement, reference_rad: FloatArray) -> RateControlOutput:
        """One sample: the measurement at this instant and the angle reference (3,) in rad."""
        ...


_AX = SESSION_AXES
_RATE = BODY_RATES


@dataclass(frozen=True)
class CycleRecord:
    """One control cycle, for the log's ``/offboard/cycle`` topic."""

    vehicle_time_s: float
    run_time_s: float
    received_s: float
    sent: bool
    reason: str  # "" when sent; else why not (stale, guard)
    latency_s: float  # sample received -> command ready (or dropped)
    solve_time_s: float
    status: str
    ok: bool
    reference_rad: FloatArray
    u_Nm: FloatArray
    controls: FloatArray
    expected_pwm_us: FloatArray
    d_hat_rad_s2: FloatArray
    x_s: FloatArray  # (6,) artificial steady state
    u_s_Nm: FloatArray
    y_s_rad: FloatArray
    expected_rate_rad_s: FloatArray  # the plan's next body rates (Figure 9's "expected rate")
    #: The sample's age on the vehicle's clock at ``received_s + latency_s`` (or at the write,
    #: when withdrawn there); NaN before the vehicle's clock is known.
    age_s: float = math.nan
    #: Rate level only (None for a torque loop): the controller's commanded body rates (as
    #: computed, before the guard), its steady input (rad/s) and the plan's next body rates.
    rate_cmd_rad_s: FloatArray | None = None
    u_s_rad_s: FloatArray | None = None
    plan_rate_rad_s: FloatArray | None = None

    def to_record(self) -> dict[str, Any]:
        """Flat JSON-ready fields with units in their names (NaN where unknown)."""
        rec: dict[str, Any] = {
            "vehicle_time_s": self.vehicle_time_s,
            "run_time_s": self.run_time_s,
            "sent": int(self.sent),
            "reason": self.reason,
            "latency_s": self.latency_s,
            "solve_time_s": self.solve_time_s,
            "age_s": self.age_s,
            "status": self.status,
            "ok": int(self.ok),
        }
        for i, ax in enumerate(_AX):
            rec[CYCLE_REFERENCE_FIELDS[i]] = float(self.reference_rad[i])
            rec[f"u_{ax}_Nm"] = float(self.u_Nm[i])
            rec[f"control_{ax}_norm"] = float(self.controls[i])
            rec[CYCLE_EXPECTED_PWM_FIELDS[i]] = float(self.expected_pwm_us[i])
            rec[f"d_hat_{ax}_rad_s2"] = float(self.d_hat_rad_s2[i])
            rec[f"x_s_{ax}_rad"] = float(self.x_s[i])
            rec[f"x_s_{_RATE[i]}_rad_s"] = float(self.x_s[3 + i])
            rec[f"u_s_{ax}_Nm"] = float(self.u_s_Nm[i])
            rec[f"y_s_{ax}_rad"] = float(self.y_s_rad[i])
            rec[CYCLE_EXPECTED_RATE_FIELDS[i]] = float(self.expected_rate_rad_s[i])
        if self.rate_cmd_rad_s is not None:
            rec["command_level"] = "rate"
            u_s = _vec(self.u_s_rad_s, 3)
            plan = _vec(self.plan_rate_rad_s, 3)
            for i, rate in enumerate(_RATE):
                rec[f"rate_cmd_{rate}_rad_s"] = float(self.rate_cmd_rad_s[i])
                rec[f"u_s_{rate}_rad_s"] = float(u_s[i])
                rec[f"plan_{rate}_rad_s"] = float(plan[i])
        return rec


def yaw_about(angles_rad: FloatArray, reference_yaw_rad: float) -> FloatArray:
    """``angles_rad`` with the yaw moved by whole turns to within half a turn of the reference:
    ATTITUDE's yaw wraps at ±pi, and a heading near south would otherwise jump by a turn
    between two samples, for the observer and the MPC alike."""
    out = np.array(angles_rad, dtype=float)
    if math.isfinite(out[2]) and math.isfinite(reference_yaw_rad):
        out[2] = reference_yaw_rad + wrap_pi(out[2] - reference_yaw_rad)
    return out


def _finite(sample: AttitudeSample) -> bool:
    return bool(np.isfinite(sample.angles_rad).all() and np.isfinite(sample.rates_rad_s).all())


def _vec(v: FloatArray | None, n: int) -> FloatArray:
    return np.full(n, math.nan) if v is None else np.asarray(v, dtype=float)


@dataclass
class LoopCounters:
    """What the loop did, for the status line and the end-of-run summary."""

    samples: int = 0
    cycles: int = 0
    sent: int = 0
    stale: int = 0
    superseded: int = 0
    fallbacks: int = 0
    guarded: int = 0


class OffboardLoop:
    """ESO + MPC on the ground station, one guarded command per control instant."""

    def __init__(
        self,
        controller: AttitudeController | RateController,
        airframe: Airframe,
        *,
        telemetry_period_s: float,
        clock: Callable[[], float],
        stale_after_s: float | None = None,
        rate_limit_rad_s: Sequence[float] | None = None,
        clock_drift: float | None = None,
    ) -> None:
        self.controller = controller
        #: Rate level (module docstring): the commands are body rates within these limits.
        self.rate_limit_rad_s = (
            None if rate_limit_rad_s is None else np.asarray(rate_limit_rad_s, dtype=float)
        )
        if self.rate_limit_rad_s is not None and not (
            self.rate_limit_rad_s.shape == (3,)
            and np.isfinite(self.rate_limit_rad_s).all()
            and (self.rate_limit_rad_s > 0).all()
        ):
            raise ValueError(
                f"rate_limit_rad_s: expected 3 positive numbers, got {rate_limit_rad_s}"
            )
        self.airframe = airframe
        self.period_s = float(controller.sample_time_s)
        self.telemetry_period_s = float(telemetry_period_s)
        #: Default (:func:`default_stale_after_s`): one control period, at least 20 ms; a
        #: command from older data is not sent.
        self.stale_after_s = (
            default_stale_after_s(self.period_s) if stale_after_s is None else stale_after_s
        )
        self._clock = clock
        self._limit = np.asarray(airframe.actuator.torque_limit_Nm, dtype=float)
        self._next_due_s: float | None = None
        self._last_vehicle_time_s = -math.inf
        self._rephase = False
        self._started = False
        #: How fast the vehicle's clock may fall behind ours (s/s) before its samples count as
        #: delayed (:class:`VehicleClock`'s ``drift``; None: its default).
        self.vehicle_clock = VehicleClock() if clock_drift is None else VehicleClock(clock_drift)
        self.counters = LoopCounters()

    def reset(self, x0: FloatArray | None = None) -> None:
        """Start again (a new run): controller state, the control grid and the counters."""
        self.controller.reset(np.zeros(6) if x0 is None else np.asarray(x0, dtype=float))
        self._next_due_s = None
        self._last_vehicle_time_s = -math.inf
        self._rephase = False
        self._started = False
        self.vehicle_clock.reset()
        self.counters = LoopCounters()

    def observe(self, sample: AttitudeSample) -> None:
        """Note a sample as soon as it is read (before any is controlled): the vehicle's clock
        estimate and the newest sample known. :meth:`on_attitude` does it for a sample newer
        than any observed."""
        self.vehicle_clock.observe(sample.vehicle_time_s, sample.now_s)

    def age_s(self, sample: AttitudeSample, local_s: float) -> float:
        """The sample's age on the vehicle's clock at local time ``local_s``."""
        return self.vehicle_clock.age(sample.vehicle_time_s, local_s)

    def due(self, sample: AttitudeSample) -> bool:
        """True when ``sample`` is the one a control step should run on."""
        if sample.vehicle_time_s <= self._last_vehicle_time_s:
            return False
        if self._next_due_s is None:
            return True
        return sample.vehicle_time_s >= self._next_due_s - self.telemetry_period_s / 2

    @property
    def rate_level(self) -> bool:
        """True when the loop commands body rates (module docstring), not torques."""
        return self.rate_limit_rad_s is not None

    def on_attitude(
        self, sample: AttitudeSample, reference_rad: FloatArray, run_time_s: float
    ) -> tuple[ActuatorCommand | RateCommand | None, CycleRecord | None]:
        """One ATTITUDE sample: a command to send (or None) and the cycle's record.

        The record is None for samples between control instants (nothing ran).
        """
        self.counters.samples += 1
        if sample.vehicle_time_s > self.vehicle_clock.newest_vehicle_s:
            self.observe(sample)  # not observed yet (older ones were, or are a backlog's)
        fresh = sample.vehicle_time_s > self._last_vehicle_time_s
        if fresh and not self.due(sample):
            return None, None
        taken = self._clock()
        ref = np.asarray(reference_rad, dtype=float)
        age = self.age_s(sample, taken)
        newest = self.vehicle_clock.newest_vehicle_s
        if fresh and age <= self.stale_after_s and sample.vehicle_time_s < newest:
            # A newer sample was already read and comes next: it takes this control instant.
            self.counters.superseded += 1
            return None, None
        if not fresh or age > self.stale_after_s:
            self.counters.stale += 1
            why = (
                "not newer than the last sample"
                if not fresh
                else f"sample {1000 * age:.0f} ms old on the vehicle clock when taken"
            )
            if fresh:  # the instant is skipped: the grid moves on, a later sample is judged anew
                self._last_vehicle_time_s = sample.vehicle_time_s
                self._advance_grid(sample.vehicle_time_s)
                self._rephase = True
            return None, self._record(sample, ref, run_time_s, None, f"stale: {why}", taken)
        self._last_vehicle_time_s = sample.vehicle_time_s
        if self._rephase:  # the first command after skipped instants: the grid starts here
            self._rephase = False
            self._next_due_s = None
        self._advance_grid(sample.vehicle_time_s)
        angles = yaw_about(sample.angles_rad, float(ref[2]))
        if not self._started and _finite(sample):
            # The observer starts from the first measured state, not from level at yaw 0: a
            # vehicle at another heading (or already flying, an autopilot's take-off) made
            # its first correction a disturbance estimate of tens of rad/s², whose fallback
            # command pitched the vehicle 5° in half a second (the 04:09 CI run, yaw 35°).
            self.controller.reset(np.concatenate([angles, sample.rates_rad_s]))
        self._started = True
        out = self.controller.step(Measurement(angles, sample.rates_rad_s), ref)
        self.counters.cycles += 1
        if not out.ok:
            self.counters.fallbacks += 1
        if self.rate_limit_rad_s is not None:
            if not isinstance(out, RateControlOutput):
                raise TypeError(f"a rate-level loop needs a rate controller, got {type(out)}")
            controls, refused = guard_rates(out.rate_cmd_rad_s, self.rate_limit_rad_s)
        else:
            if not isinstance(out, ControlOutput):
                raise TypeError(f"a torque loop needs a torque controller, got {type(out)}")
            controls, refused = guard(out.u_Nm, self._limit)
        ready = self._clock()
        if controls is None:
            self.counters.guarded += 1
            return None, self._record(sample, ref, run_time_s, out, refused, ready)
        age = self.age_s(sample, ready)
        if age > self.stale_after_s:
            self.counters.stale += 1
            reason = f"stale: command ready when the sample was {1000 * age:.1f} ms old"
            return None, self._record(sample, ref, run_time_s, out, reason, ready, controls)
        self.counters.sent += 1
        cmd: ActuatorCommand | RateCommand
        if isinstance(out, RateControlOutput):
            cmd = RateCommand(controls, sample.vehicle_time_s)
        else:
            cmd = ActuatorCommand(
                controls, np.asarray(out.u_Nm, dtype=float), sample.vehicle_time_s
            )
        return cmd, self._record(sample, ref, run_time_s, out, "", ready, controls)

    def withdraw(
        self, rec: CycleRecord, age_s: float, reason: str | None = None, *, guarded: bool = False
    ) -> CycleRecord:
        """The command of ``rec`` was not written after all (too old by the time it could be,
        or no connection): counted stale instead of sent (``guarded``: counted guarded, the
        message builder refused it); the record says so (``reason``, by default the sample's
        age at the write)."""
        import dataclasses

        self.counters.sent -= 1
        if guarded:
            self.counters.guarded += 1
        else:
            self.counters.stale += 1
        if reason is None:
            reason = f"stale: sample {1000 * age_s:.0f} ms old on the vehicle clock at the write"
        return dataclasses.replace(rec, sent=False, reason=reason, age_s=age_s)

    def _advance_grid(self, vehicle_time_s: float) -> None:
        if self._next_due_s is None or vehicle_time_s - self._next_due_s > self.period_s:
            self._next_due_s = vehicle_time_s  # first step, or after a gap: restart the grid
        self._next_due_s += self.period_s

    def _record(
        self,
        s: AttitudeSample,
        ref: FloatArray,
        run_time_s: float,
        out: ControlOutput | RateControlOutput | None,
        reason: str,
        at: float,
        controls: FloatArray | None = None,
    ) -> CycleRecord:
        nan3 = np.full(3, math.nan)
        x_pred = _vec(out.x_pred if out is not None else None, 6)
        rate_cmd: FloatArray | None = None
        u_s_rate: FloatArray | None = None
        plan_rate: FloatArray | None = None
        if self.rate_limit_rad_s is not None:
            # A rate-level cycle: no torque and no PWM of ours (the autopilot maps its own), the
            # rates sent as ``expected_*`` (Figure 9's expected rate off-board on an autopilot,
            # issue 12) and as a share of the limits in ``control_*_norm``; the controller's
            # internals in the rate fields.
            assert out is None or isinstance(out, RateControlOutput)
            u = u_s = pwm = nan3
            sent_rates = nan3 if controls is None else np.asarray(controls, dtype=float)
            norm, expected_rate = sent_rates / self.rate_limit_rad_s, sent_rates
            rate_cmd = _vec(out.rate_cmd_rad_s if out is not None else None, 3)
            u_s_rate = _vec(out.u_s if out is not None else None, 3)
            plan_rate = x_pred[3:6]
        else:
            assert out is None or isinstance(out, ControlOutput)
            u = nan3 if out is None else np.asarray(out.u_Nm, dtype=float)
            u_s = _vec(out.u_s if out is not None else None, 3)
            pwm = expected_pwm_us(u, self.airframe.pwm) if np.isfinite(u).all() else nan3
            norm, expected_rate = (nan3 if controls is None else controls), x_pred[3:6]
        return CycleRecord(
            vehicle_time_s=s.vehicle_time_s,
            run_time_s=run_time_s,
            received_s=s.now_s,
            sent=reason == "",
            reason=reason,
            latency_s=at - s.now_s,
            age_s=self.age_s(s, at),
            solve_time_s=0.0 if out is None else out.solve_time_s,
            status="not run" if out is None else out.status,
            ok=out is not None and out.ok,
            reference_rad=ref,
            u_Nm=u,
            controls=norm,
            expected_pwm_us=pwm,
            d_hat_rad_s2=_vec(out.d_hat if out is not None else None, 3),
            x_s=_vec(out.x_s if out is not None else None, 6),
            u_s_Nm=u_s,
            y_s_rad=_vec(out.y_s if out is not None else None, 3),
            expected_rate_rad_s=expected_rate,
            rate_cmd_rad_s=rate_cmd,
            u_s_rad_s=u_s_rate,
            plan_rate_rad_s=plan_rate,
        )


def rate_offboard_controller(response: RateResponse, cfg: ControllerConfig) -> RateController:
    """The ESO + MPC of ``cfg`` at rate level (:class:`~controller.rate_eso_mpc.
    RateEsoMpcController`) for a vehicle whose rate loop follows ``response`` (the autopilot
    profile's): the MPC's input bounds are the response's rate limits, the same limits
    :func:`guard_rates` clips to, so a command the plan makes is never altered by the guard.

    The observer measures what ``cfg.eso.measured`` says (the paper's C, angles only). Tried
    with the body rates measured too on ArduPilot's coax SITL: after one cycle skipped as
    stale the rate innovation threw the disturbance estimate to 40 rad/s² and the loop hit
    the tracking limit; with angles only the same card completed (README, "Flying ArduPilot
    and PX4").
    """
    import dataclasses

    # The input weight of every axis is the largest of cfg's (roll and pitch's 0.2): the
    # paper's cheap yaw torque (0.02) made a bang-bang yaw rate of +-0.5 rad/s here, a 1 deg
    # limit cycle on ArduPilot's slow coax yaw (SITL flight, 2026-12-20).
    r_diag = (max(cfg.mpc.r_diag),) * 3
    # The horizon covers the slowest axis' delay and lags (rate_horizon: with the paper's 4
    # periods ArduPilot's yaw had one period left to stop in, and the terminal constraint
    # made Problem (10) infeasible whenever its rate was above what the bound stops).
    horizon = rate_horizon(response, cfg.sample_time_s, cfg.mpc.horizon)
    # The steady-state set is the rate model's exact one (zero body rates, u_s = -tau d_hat,
    # with d_hat limited to what the bounds hold: never empty). The paper's linearized set at a
    # state with body rates carries the kinematics' affine term, which can ask for a steady rate
    # the bounds cannot hold: re-run on a flight's samples (ArduPilot SITL, 216 plans), it gave
    # 24 plans past OSQP's iteration limit (up to 0.49 s each) and 30 old shifted plans, the
    # exact set none (its failures all solved by the soft terminal, p99 19 ms).
    # The offset weight S grows with the horizon (S N / N_cfg): the plan pays Q on each of its N
    # states' distance to the artificial steady state and S once on that state's distance to
    # the reference, so at 11 periods with the paper's S the steady state was placed nearer the
    # vehicle and the roll step's 90 % rise took 1.29 s instead of 0.85 s (0.94 s scaled).
    scale = horizon / cfg.mpc.horizon
    s0, s1, s2 = cfg.mpc.s_diag
    s_diag = (s0 * scale, s1 * scale, s2 * scale)
    mpc = dataclasses.replace(
        cfg.mpc,
        r_diag=r_diag,
        horizon=horizon,
        s_diag=s_diag,
        steady_state_set="exact",
    )
    return RateEsoMpcController(response, dataclasses.replace(cfg, mpc=mpc))


def offboard_loop(
    controller: AttitudeController | RateController,
    airframe: Airframe,
    *,
    telemetry_period_s: float,
    clock: Callable[[], float],
    rate_response: RateResponse | None = None,
    clock_drift: float | None = None,
) -> OffboardLoop:
    """The off-board loop of ``controller``, reset: at rate level when ``rate_response`` is
    given (its limits are the guard's), torques otherwise; ``clock_drift`` as for
    :class:`OffboardLoop` (the autopilot profile's ``vehicle_clock_drift``)."""
    loop = OffboardLoop(
        controller,
        airframe,
        telemetry_period_s=telemetry_period_s,
        clock=clock,
        rate_limit_rad_s=None if rate_response is None else rate_response.rate_limit_rad_s,
        clock_drift=clock_drift,
    )
    loop.reset()
    return loop


def offboard_controller(airframe: Airframe, cfg: ControllerConfig) -> AttitudeController:
    """The ESO + MPC of ``cfg`` (a ControllerConfig) for flying ``airframe`` off-board.

    The MPC's input bounds are :func:`coaxgcs.contract.bounds.mpc_input_bounds`, at most the
    airframe's torque limits: the vehicle refuses anything beyond them (a normalized control
    outside [-1, 1]), so the plan must respect them. The
    airframe's servo lag is the controller's input delay (the ESO predicts with the inputs that
    acted, the MPC plans from the state when the command acts): without it the 20 Hz loop with
    the right inertia had about 10 ms of delay margin left and diverged at load.
    """
    import dataclasses

    from controller.eso_mpc import EsoMpcController

    mpc = dataclasses.replace(cfg.mpc, input_limit_Nm=mpc_input_bounds(airframe, cfg))
    return EsoMpcController.from_config(
        airframe.rigid_body,
        dataclasses.replace(cfg, mpc=mpc),
        input_delay_s=airframe.actuator.time_constant_s,
    )
