"""Parameters of the airframe and the controllers, as frozen dataclasses.

These are plain values with range checks; reading them from TOML is the application's job
(:mod:`coaxgcs.config`). Field names carry their units. Every default is the paper's value where
the paper gives one (Table 1, Section 4.1), otherwise the decision recorded in
``docs/paper-notes.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

Vec3 = tuple[float, float, float]
Vec6 = tuple[float, float, float, float, float, float]


class InvalidParameter(ValueError):
    """A parameter value is out of its range; ``field`` names it, ``problem`` says what is wrong."""

    def __init__(self, field: str, problem: str) -> None:
        self.field = field
        self.problem = problem
        super().__init__(f"{field}: {problem}")


def _require(ok: bool, name: str, problem: str) -> None:
    if not ok:
        raise InvalidParameter(name, problem)


def _positive(values: tuple[float, ...], name: str) -> None:
    _require(
        all(math.isfinite(v) and v > 0 for v in values),
        name,
        f"expected positive numbers, got {values}",
    )


def _non_negative(values: tuple[float, ...], name: str) -> None:
    _require(
        all(math.isfinite(v) and v >= 0 for v in values),
        name,
        f"expected non-negative numbers, got {values}",
    )


# --------------------------------------------------------------------------------------------
# Airframe


@dataclass(frozen=True)
class RigidBody:
    """Table 1 of the paper."""

    inertia_kg_m2: Vec3 = (0.0768, 0.0775, 0.0361)
    mass_kg: float = 2.84
    gravity_m_s2: float = 9.8

    def __post_init__(self) -> None:
        _positive(self.inertia_kg_m2, "inertia_kg_m2")
        _positive((self.mass_kg,), "mass_kg")
        _positive((self.gravity_m_s2,), "gravity_m_s2")


@dataclass(frozen=True)
class Actuator:
    """What a real airframe adds between the commanded and the applied torque."""

    torque_limit_Nm: Vec3 = (4.0, 4.0, 2.0)
    time_constant_s: float = 0.02
    rate_limit_Nm_s: Vec3 = (200.0, 200.0, 100.0)

    def __post_init__(self) -> None:
        _positive(self.torque_limit_Nm, "torque_limit_Nm")
        _non_negative((self.time_constant_s,), "time_constant_s")
        _positive(self.rate_limit_Nm_s, "rate_limit_Nm_s")


@dataclass(frozen=True)
class PwmMapping:
    """Torque to servo PWM, per axis: ``pwm = neutral + us_per_Nm * torque``, clipped to range.

    1540 µs at zero roll input, as in the paper's Figure 9.
    """

    neutral_us: Vec3 = (1540.0, 1540.0, 1540.0)
    us_per_Nm: Vec3 = (100.0, 100.0, 200.0)
    min_us: float = 1000.0
    max_us: float = 2000.0

    def __post_init__(self) -> None:
        _require(self.min_us < self.max_us, "min_us", "expected min_us < max_us")
        _require(
            all(self.min_us <= n <= self.max_us for n in self.neutral_us),
            "neutral_us",
            f"expected values within [{self.min_us}, {self.max_us}]",
        )
        _require(
            all(math.isfinite(v) and v != 0 for v in self.us_per_Nm),
            "us_per_Nm",
            "expected finite, non-zero numbers",
        )


@dataclass(frozen=True)
class Airframe:
    """The coaxial drone: rigid body, actuators and PWM mapping."""

    rigid_body: RigidBody = field(default_factory=RigidBody)
    actuator: Actuator = field(default_factory=Actuator)
    pwm: PwmMapping = field(default_factory=PwmMapping)


# --------------------------------------------------------------------------------------------
# Controllers

PAPER_ESO_POLES: tuple[tuple[float, float], ...] = (
    (-40.0, 0.0),
    (-32.0, 20.0),
    (-32.0, -20.0),
    (-24.0, 18.0),
    (-24.0, -18.0),
    (-16.0, 12.0),
    (-16.0, -12.0),
    (-5.0, 6.0),
    (-5.0, -6.0),
)


#: Which axes each of PAPER_ESO_POLES' observer modes belongs to (EsoConfig.pole_axes); chosen
#: by ``python -m controller.eso_placement`` (README "Reproducing the paper").
PAPER_POLE_AXES: tuple[str, ...] = (
    "roll",  # -40
    "pitch",  # -32 +- 20i
    "pitch",
    "yaw",  # -24 +- 18i
    "yaw",
    "roll",  # -16 +- 12i
    "roll",
    "pitch+yaw",  # -5 +- 6i, shared
    "pitch+yaw",
)
PAPER_SHARED_MIX: tuple[float, float] = (0.0, 1.0)


@dataclass(frozen=True)
class EsoConfig:
    """Extended state observer (Section 3.1, corrected as in docs/paper-notes.md).

    ``poles`` are continuous-time poles as ``(real, imag)`` pairs in 1/s, mapped to the discrete
    observer by ``z = exp(s * Ts)``. ``tuning = "bandwidth"`` instead places, per axis, a triple
    pole at ``-bandwidth_rad_s`` (ADRC style).
    """

    tuning: Literal["poles", "bandwidth"] = "poles"
    poles: tuple[tuple[float, float], ...] = PAPER_ESO_POLES
    bandwidth_rad_s: Vec3 = (20.0, 20.0, 20.0)
    measured: Literal["angles", "angles_and_rates"] = "angles"
    #: How the multi-output gain for ``poles`` is chosen (it is not unique): "axis_assigned"
    #: confines each pole's observer mode to the axes ``pole_axes`` names (small cross-axis
    #: coupling; :func:`controller.eso.axis_assigned_gain`; measured angles only, with rates
    #: measured too YT is used), "yt" takes ``scipy.signal.place_poles``' robust (YT) gain,
    #: which couples every axis.
    placement: Literal["axis_assigned", "yt"] = "axis_assigned"
    #: Per pole of ``poles``: "roll", "pitch", "yaw", or "A+B" for a complex pair whose mode is
    #: shared by two axes (direction ``e_A + shared_mix e_B``, ``shared_mix`` = [re, im]).
    pole_axes: tuple[str, ...] = PAPER_POLE_AXES
    shared_mix: tuple[float, float] = PAPER_SHARED_MIX

    def __post_init__(self) -> None:
        _require(len(self.poles) == 9, "poles", f"expected 9 poles, got {len(self.poles)}")
        _require(
            all(math.isfinite(re) and math.isfinite(im) and re < 0 for re, im in self.poles),
            "poles",
            "expected finite poles with negative real part",
        )
        pairs = sorted((re, im) for re, im in self.poles if im != 0)
        conj = sorted((re, -im) for re, im in self.poles if im != 0)
        _require(pairs == conj, "poles", "expected complex poles in conjugate pairs")
        _positive(self.bandwidth_rad_s, "bandwidth_rad_s")
        if self.placement == "axis_assigned" and self.tuning == "poles":
            _require(
                len(self.pole_axes) == len(self.poles),
                "pole_axes",
                f"expected one axis per pole ({len(self.poles)}), got {len(self.pole_axes)}",
            )
            names = {"roll", "pitch", "yaw"}
            _require(
                all(
                    a in names or (a.count("+") == 1 and set(a.split("+")) <= names)
                    for a in self.pole_axes
                ),
                "pole_axes",
                f"expected roll, pitch, yaw or A+B per pole, got {list(self.pole_axes)}",
            )
        _require(
            all(math.isfinite(v) for v in self.shared_mix),
            "shared_mix",
            f"expected two finite numbers, got {self.shared_mix}",
        )


#: MPC horizons the numerics accept (simulation, the off-board loop on the ground station).
HORIZON_RANGE = (1, 100)
#: MPC horizons a vehicle runs on board: its QP must solve within one control period on the
#: flight computer, so the vehicle refuses longer ones (the vehicle contract's ``MPC_N`` range
#: is this one). A controller file meant for upload is checked with :func:`check_onboard`.
ONBOARD_HORIZON_RANGE = (1, 30)


@dataclass(frozen=True)
class MpcConfig:
    """Steady-state MPC, Problem (10) of the paper."""

    horizon: int = 4
    q_diag: Vec6 = (100.0, 100.0, 100.0, 10.0, 10.0, 10.0)
    r_diag: Vec3 = (0.2, 0.2, 0.02)
    s_diag: Vec3 = (1000.0, 1000.0, 1000.0)
    input_limit_Nm: Vec3 = (8.0, 8.0, 8.0)
    #: ``u^s`` is kept within this share of the input bounds so the shifted plan stays feasible.
    steady_state_margin: float = 0.98
    #: "linearized": the paper's Z^s_Lin(x_t); "exact": zero body rates, u^s = -J d_hat.
    steady_state_set: Literal["linearized", "exact"] = "linearized"
    #: Initial state x_t: "auto" uses measured rates when the ESO measures them, else the estimate.
    initial_state: Literal["auto", "measured", "estimated"] = "auto"
    #: First fallback when the QP is not solved: "soft_terminal" re-solves with the terminal
    #: constraint x_N = x^s replaced by the penalty soft_terminal_weight * |x_N - x^s|^2, then
    #: falls through to "shifted_plan" (the last solved plan, shifted), then "safe_input"
    #: (-J d_hat clipped to the bounds; zero where d_hat is not finite).
    fallback: Literal["soft_terminal", "shifted_plan", "safe_input"] = "soft_terminal"
    soft_terminal_weight: float = 1.0e4

    def __post_init__(self) -> None:
        lo, hi = HORIZON_RANGE
        _require(lo <= self.horizon <= hi, "horizon", f"expected {lo}..{hi}, got {self.horizon}")
        _positive((self.soft_terminal_weight,), "soft_terminal_weight")
        _non_negative(self.q_diag, "q_diag")
        _positive(self.r_diag, "r_diag")
        _positive(self.s_diag, "s_diag")
        _positive(self.input_limit_Nm, "input_limit_Nm")
        _require(
            0.0 < self.steady_state_margin <= 1.0,
            "steady_state_margin",
            f"expected a number in (0, 1], got {self.steady_state_margin}",
        )


@dataclass(frozen=True)
class SolverConfig:
    """OSQP settings for every MPC in the package."""

    eps_abs: float = 1e-5
    eps_rel: float = 1e-5
    max_iter: int = 4000
    polishing: bool = False
    #: Test for convergence every this many iterations (OSQP's default 25 rounds every solve
    #: up to a multiple of 25; 5 saves about a fifth of the iterations here).
    check_termination: int = 5
    #: ADMM relaxation. OSQP's default 1.6 over-relaxes; warm-started from the previous step,
    #: Problem (10) converged in a median of 5 iterations with 1.0 against 20 with 1.6, with a
    #: smaller first-input error (benchmarks/controller_step.py).
    alpha: float = 1.0

    def __post_init__(self) -> None:
        _require(
            math.isfinite(self.alpha) and 0.0 < self.alpha < 2.0,
            "alpha",
            f"expected a number in (0, 2), got {self.alpha}",
        )
        _positive((self.eps_abs,), "eps_abs")
        _positive((self.eps_rel,), "eps_rel")
        _require(self.max_iter >= 1, "max_iter", f"expected >= 1, got {self.max_iter}")
        _require(
            self.check_termination >= 1,
            "check_termination",
            f"expected >= 1, got {self.check_termination}",
        )


@dataclass(frozen=True)
class LtvMpcConfig:
    """ESO-LTV-MPC baseline: classic tracking MPC on the LTV model along the previous plan.

    It shares N, Q, R, the bounds, the solver settings and the fallback chain with ``[mpc]``.
    ``terminal``: "reference_steady_state" imposes ``x_N = [y_r, 0]`` (the reference's steady
    state); "riccati" drops the constraint and weights ``x_N - x_r`` by the solution P of the
    discrete Riccati equation of the hover linearization (the classic terminal cost); "none"
    drops the constraint and weights ``x_N`` by Q like the other stages.
    """

    terminal: Literal["reference_steady_state", "riccati", "none"] = "reference_steady_state"


@dataclass(frozen=True)
class SmcConfig:
    """Sliding-mode baseline, per axis: ``s = e_dot + lambda * e``, boundary layer ``phi``.

    ``u = J (-lambda e_dot - gyroscopic term - gain sat(s / phi))`` clipped to ``[mpc]``'s input
    bounds (:mod:`controller.smc`). ``gain_rad_s2`` must exceed the disturbance to reject it;
    inside the layer a constant disturbance ``d`` leaves the error ``phi d / (gain lambda)``.
    """

    lambda_per_s: Vec3 = (3.0, 3.0, 3.0)
    gain_rad_s2: Vec3 = (6.0, 6.0, 6.0)
    boundary_layer_rad_s: Vec3 = (0.2, 0.2, 0.2)

    def __post_init__(self) -> None:
        _positive(self.lambda_per_s, "lambda_per_s")
        _positive(self.gain_rad_s2, "gain_rad_s2")
        _positive(self.boundary_layer_rad_s, "boundary_layer_rad_s")


@dataclass(frozen=True)
class ControllerConfig:
    """Everything ``configs/controller.toml`` holds."""

    sample_time_s: float = 0.05
    eso: EsoConfig = field(default_factory=EsoConfig)
    mpc: MpcConfig = field(default_factory=MpcConfig)
    solver: SolverConfig = field(default_factory=SolverConfig)
    ltv_mpc: LtvMpcConfig = field(default_factory=LtvMpcConfig)
    smc: SmcConfig = field(default_factory=SmcConfig)

    @property
    def x_t_measured(self) -> bool:
        """Whether the MPC starts from the measurement (else the ESO's estimate).

        ``mpc.initial_state`` "auto" takes the measurement when the ESO measures rates.
        """
        mode = self.mpc.initial_state
        return mode == "measured" or (mode == "auto" and self.eso.measured == "angles_and_rates")

    def __post_init__(self) -> None:
        _require(
            math.isfinite(self.sample_time_s) and 1e-4 <= self.sample_time_s <= 1.0,
            "sample_time_s",
            f"expected a period in [0.0001, 1] s, got {self.sample_time_s}",
        )


def check_onboard(config: ControllerConfig) -> None:
    """Refuse a controller a vehicle cannot run on board (:class:`InvalidParameter` naming the
    field): today its horizon, beyond :data:`ONBOARD_HORIZON_RANGE`."""
    lo, hi = ONBOARD_HORIZON_RANGE
    n = config.mpc.horizon
    _require(lo <= n <= hi, "mpc.horizon", f"expected {lo}..{hi} on board, got {n}")
