"""Robustness campaigns, the pure part: which runs a campaign makes and the scenario of each.

A campaign is a base :class:`~controller.scenario.Scenario`, a set of controllers, parameters
varied at random (``uniform``, ``normal``, ``choice``) or on a grid, and pass criteria
(:class:`Criteria`). Run ``i`` draws its random values from ``SeedSequence([seed, i])`` alone,
in the sorted order of the parameter names, so a run is the same whatever else runs, in which
order, on which machine: :func:`run_spec` is a pure function of the campaign and the index.

Parameters (``PARAMETERS``), per axis (roll, pitch, yaw) unless marked scalar:

- ``inertia_scale``: the plant's inertia over the controllers' model (model mismatch);
- ``dt_s`` (scalar): the sample period of every controller;
- ``x0_angle_rad``, ``x0_rate_rad_s``: the initial state;
- ``reference_rad``: the constant reference;
- ``disturbance_constant``, ``disturbance_sine_amplitude``, ``disturbance_sine_freq_rad_s``,
  ``disturbance_sine_phase_rad``: the disturbance, in the base scenario's units;
- ``input_limit_Nm``: the input bounds of every controller and the plant's saturation;
- ``noise_std_rad``, ``noise_std_rad_s``: measurement noise; ``delay_s`` (scalar): its delay.

Every run also gets its own measurement-noise and gust seeds from its run seed.

No files, no clocks: reading the TOML and running many of these is :mod:`coaxgcs.campaign`'s.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from controller.params import InvalidParameter, Vec3
from controller.scenario import CONTROLLER_NAMES, ControllerName, Scenario

AXES = ("roll", "pitch", "yaw")
#: name -> whether it has one value per axis
PARAMETERS: dict[str, bool] = {
    "inertia_scale": True,
    "dt_s": False,
    "x0_angle_rad": True,
    "x0_rate_rad_s": True,
    "reference_rad": True,
    "disturbance_constant": True,
    "disturbance_sine_amplitude": True,
    "disturbance_sine_freq_rad_s": True,
    "disturbance_sine_phase_rad": True,
    "input_limit_Nm": True,
    "noise_std_rad": True,
    "noise_std_rad_s": True,
    "delay_s": False,
}
#: Parameters that must be > 0 and >= 0: a range reaching outside is refused at load time.
POSITIVE = frozenset({"inertia_scale", "dt_s", "input_limit_Nm"})
NON_NEGATIVE = frozenset(
    {"delay_s", "noise_std_rad", "noise_std_rad_s", "disturbance_sine_freq_rad_s"}
)
#: Campaign controllers: the simulator's four, and the LTV-MPC in each terminal form.
LTV_FORMS = ("reference_steady_state", "riccati", "none")
CAMPAIGN_CONTROLLERS: tuple[str, ...] = CONTROLLER_NAMES + tuple(
    f"eso_ltv_mpc/{form}" for form in LTV_FORMS
)

Distribution = Literal["uniform", "normal", "choice"]


def _require(ok: bool, name: str, problem: str) -> None:
    if not ok:
        raise InvalidParameter(name, problem)


def _finite(values: tuple[float, ...], name: str) -> None:
    _require(
        all(isinstance(v, float | int) and math.isfinite(v) for v in values),
        name,
        f"expected finite numbers, got {list(values)}",
    )


@dataclass(frozen=True)
class RandomParameter:
    """One parameter drawn at random per run (per axis independently, for the ``axes``).

    ``uniform``: in ``[low, high]``; ``normal``: ``mean + std * N(0, 1)``, clipped to
    ``[low, high]`` when given; ``choice``: one of ``values`` with equal probability.
    """

    name: str
    dist: Distribution
    axes: tuple[str, ...] = AXES
    low: float | None = None
    high: float | None = None
    mean: float | None = None
    std: float | None = None
    values: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        key = f"vary.{self.name}"
        _check_name_axes(self.name, self.axes, key)
        if self.dist == "uniform":
            _require(
                self.low is not None and self.high is not None,
                key,
                "uniform needs low and high",
            )
            assert self.low is not None and self.high is not None
            _finite((self.low, self.high), f"{key}.low/high")
            _require(
                self.low <= self.high,
                f"{key}.high",
                f"expected low <= high, got [{self.low}, {self.high}] (an empty range)",
            )
            _check_domain(self.name, (self.low, self.high), f"{key}.low")
        elif self.dist == "normal":
            _require(self.mean is not None and self.std is not None, key, "normal needs mean, std")
            assert self.mean is not None and self.std is not None
            _finite((self.mean, self.std), f"{key}.mean/std")
            _require(self.std >= 0, f"{key}.std", f"expected std >= 0, got {self.std}")
            for bound in (self.low, self.high):
                if bound is not None:
                    _finite((bound,), f"{key}.low/high")
            if self.low is not None and self.high is not None:
                _require(self.low <= self.high, f"{key}.high", "expected low <= high")
            if self.name in POSITIVE | NON_NEGATIVE:
                _require(
                    self.low is not None,
                    f"{key}.low",
                    f"{self.name} has a bounded domain: a normal draw needs low to clip it",
                )
                assert self.low is not None
                _check_domain(self.name, (self.low,), f"{key}.low")
        else:
            _require(len(self.values) > 0, f"{key}.values", "expected at least one value")
            _finite(self.values, f"{key}.values")
            _check_domain(self.name, self.values, f"{key}.values")

    def draw(self, rng: np.random.Generator) -> float:
        """One value (a fixed number of draws from ``rng`` per call, whatever the value)."""
        if self.dist == "uniform":
            assert self.low is not None and self.high is not None
            return float(rng.uniform(self.low, self.high))
        if self.dist == "normal":
            assert self.mean is not None and self.std is not None
            v = self.mean + self.std * float(rng.standard_normal())
            lo = -math.inf if self.low is None else self.low
            hi = math.inf if self.high is None else self.high
            return float(min(max(v, lo), hi))
        return float(self.values[int(rng.integers(len(self.values)))])


@dataclass(frozen=True)
class GridParameter:
    """One parameter on a grid: ``values`` (the same on each of ``axes``, one grid dimension
    per axis)."""

    name: str
    values: tuple[float, ...]
    axes: tuple[str, ...] = AXES

    def __post_init__(self) -> None:
        key = f"grid.{self.name}"
        _check_name_axes(self.name, self.axes, key)
        _require(len(self.values) > 0, f"{key}.values", "expected at least one value (empty grid)")
        _finite(self.values, f"{key}.values")
        _check_domain(self.name, self.values, f"{key}.values")


def _check_domain(name: str, values: tuple[float, ...], key: str) -> None:
    """Values a parameter can take must lie in its domain (positive / non-negative)."""
    if name in POSITIVE:
        _require(
            all(v > 0 for v in values),
            key,
            f"{name} must be positive; the range reaches {min(values)} (a negative range)",
        )
    elif name in NON_NEGATIVE:
        _require(
            all(v >= 0 for v in values),
            key,
            f"{name} must be non-negative; the range reaches {min(values)} (a negative range)",
        )


def _check_name_axes(name: str, axes: tuple[str, ...], key: str) -> None:
    _require(
        name in PARAMETERS,
        key,
        f"unknown parameter (expected one of: {', '.join(sorted(PARAMETERS))})",
    )
    if PARAMETERS[name]:
        _require(
            len(axes) > 0 and all(a in AXES for a in axes) and len(set(axes)) == len(axes),
            f"{key}.axes",
            f"expected distinct axes among {list(AXES)}, got {list(axes)}",
        )


@dataclass(frozen=True)
class Criteria:
    """What a run of one controller must meet on every axis to pass.

    ``None`` (the default of each) leaves a criterion out. A diverged run, a run that raised and
    a metric that is not finite always fail. Wall-clock figures (step times) never decide.
    """

    settling_5pct_s_max: float | None = None
    settling_2pct_s_max: float | None = None
    steady_state_error_rad_max: float | None = None
    overshoot_pct_max: float | None = None
    oscillation_amplitude_rad_max: float | None = None
    solver_failures_max: int | None = None

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if v is not None:
                _require(
                    math.isfinite(v) and v >= 0,
                    f.name,
                    f"expected a non-negative number, got {v}",
                )


@dataclass(frozen=True)
class Campaign:
    """A campaign: the base scenario, controllers, random and grid parameters, criteria.

    ``runs``: random runs, or with a grid, runs per grid point. Run ``i`` is grid point
    ``i // runs`` (row-major over the grid's dimensions in file order) and repetition
    ``i % runs``.
    """

    name: str
    base: Scenario
    controllers: tuple[str, ...]
    runs: int = 1
    seed: int = 0
    random: tuple[RandomParameter, ...] = ()
    grid: tuple[GridParameter, ...] = ()
    criteria: Criteria = field(default_factory=Criteria)
    description: str = ""

    def __post_init__(self) -> None:
        _require(len(self.controllers) > 0, "controllers", "expected at least one controller")
        for c in self.controllers:
            _require(
                c in CAMPAIGN_CONTROLLERS,
                "controllers",
                f"unknown controller {c!r} (expected one of: {', '.join(CAMPAIGN_CONTROLLERS)})",
            )
        _require(
            len(set(self.controllers)) == len(self.controllers),
            "controllers",
            "expected each controller once",
        )
        _require(1 <= self.runs <= 10_000_000, "runs", f"expected 1..10000000, got {self.runs}")
        _require(self.seed >= 0, "seed", f"expected a non-negative integer, got {self.seed}")
        seen: set[tuple[str, str]] = set()
        params: tuple[RandomParameter | GridParameter, ...] = (*self.random, *self.grid)
        for p in params:
            for axis in p.axes if PARAMETERS[p.name] else ("",):
                key = (p.name, axis)
                _require(
                    key not in seen,
                    p.name,
                    f"varied twice{' on ' + axis if axis else ''} (random and grid, or twice)",
                )
                seen.add(key)

    @property
    def grid_shape(self) -> tuple[int, ...]:
        """Sizes of the grid's dimensions (one per grid parameter and axis)."""
        return tuple(len(g.values) for g in self.grid for _ in _axes_of(g))

    @property
    def n_runs(self) -> int:
        """Total number of runs (each simulates every controller)."""
        return self.runs * math.prod(self.grid_shape)

    @property
    def columns(self) -> tuple[str, ...]:
        """The varied values' column names, ``name`` or ``name.axis``, sorted."""
        params: tuple[RandomParameter | GridParameter, ...] = (*self.random, *self.grid)
        cols = [_column(p.name, a) for p in params for a in _axes_of(p)]
        return tuple(sorted(cols))


def _axes_of(p: RandomParameter | GridParameter) -> tuple[str, ...]:
    return p.axes if PARAMETERS[p.name] else ("",)


def _column(name: str, axis: str) -> str:
    return f"{name}.{axis}" if axis else name


@dataclass(frozen=True)
class RunSpec:
    """One run: its index, seed (from the campaign's seed and the index) and varied values."""

    index: int
    seed: int
    values: dict[str, float]


def run_spec(campaign: Campaign, index: int) -> RunSpec:
    """The ``index``-th run of ``campaign`` (a pure function of both)."""
    if not 0 <= index < campaign.n_runs:
        raise IndexError(f"run {index}: expected 0..{campaign.n_runs - 1}")
    ss = np.random.SeedSequence([campaign.seed, index])
    run_seed = int(ss.generate_state(1, dtype=np.uint32)[0])
    rng = np.random.default_rng(ss)
    values: dict[str, float] = {}
    point = index // campaign.runs
    dims = [(g, a) for g in campaign.grid for a in _axes_of(g)]
    for (g, a), n in zip(reversed(dims), reversed(campaign.grid_shape), strict=True):
        values[_column(g.name, a)] = float(g.values[point % n])
        point //= n
    for p in sorted(campaign.random, key=lambda p: p.name):
        for a in _axes_of(p):
            values[_column(p.name, a)] = p.draw(rng)
    return RunSpec(index=index, seed=run_seed, values=dict(sorted(values.items())))


def run_specs(campaign: Campaign, skip: set[int] | None = None) -> Iterator[RunSpec]:
    """Every run in index order, lazily, leaving out the indices in ``skip``."""
    for i in range(campaign.n_runs):
        if skip is None or i not in skip:
            yield run_spec(campaign, i)


def _set_axes(base: tuple[float, ...], values: dict[str, float], name: str) -> Vec3:
    """``base`` (3 values) with the axes ``values`` holds for ``name`` replaced."""
    out = list(base)
    for i, a in enumerate(AXES):
        v = values.get(f"{name}.{a}")
        if v is not None:
            out[i] = v
    return (out[0], out[1], out[2])


def scenario_for(campaign: Campaign, spec: RunSpec, controller: str) -> Scenario:
    """The scenario of one run and one campaign controller.

    Raises :class:`~controller.params.InvalidParameter` when the drawn values make an invalid
    scenario (e.g. a negative period): the campaign records that run as an error.
    """
    base = campaign.base
    v = spec.values
    name: ControllerName
    cfg = base.controller
    if controller.startswith("eso_ltv_mpc/"):
        form = controller.split("/", 1)[1]
        cfg = dataclasses.replace(
            cfg,
            ltv_mpc=dataclasses.replace(cfg.ltv_mpc, terminal=form),  # type: ignore[arg-type]
        )
        name = "eso_ltv_mpc"
    else:
        name = controller  # type: ignore[assignment]
    limits = _set_axes(cfg.mpc.input_limit_Nm, v, "input_limit_Nm")
    cfg = dataclasses.replace(cfg, mpc=dataclasses.replace(cfg.mpc, input_limit_Nm=limits))
    x0 = (*_set_axes(base.x0[:3], v, "x0_angle_rad"), *_set_axes(base.x0[3:], v, "x0_rate_rad_s"))
    dist = base.disturbance
    dist = dataclasses.replace(
        dist,
        constant=_set_axes(dist.constant, v, "disturbance_constant"),
        sine_amplitude=_set_axes(dist.sine_amplitude, v, "disturbance_sine_amplitude"),
        sine_freq_rad_s=_set_axes(dist.sine_freq_rad_s, v, "disturbance_sine_freq_rad_s"),
        sine_phase_rad=_set_axes(dist.sine_phase_rad, v, "disturbance_sine_phase_rad"),
        gust_seed=spec.seed,
    )
    meas = base.measurement
    meas = dataclasses.replace(
        meas,
        noise_std_rad=_set_axes(meas.noise_std_rad, v, "noise_std_rad"),
        noise_std_rad_s=_set_axes(meas.noise_std_rad_s, v, "noise_std_rad_s"),
        delay_s=v.get("delay_s", meas.delay_s),
        seed=spec.seed,
    )
    dt = v.get("dt_s", base.dt_s)
    return dataclasses.replace(
        base,
        name=f"{campaign.name}#{spec.index}",
        dt_s=dt,
        x0=x0,
        reference_rad=_set_axes(base.reference_rad, v, "reference_rad"),
        controllers=(name,),
        disturbance=dist,
        measurement=meas,
        plant_inertia_scale=_set_axes(base.plant_inertia_scale, v, "inertia_scale"),
        controller=dataclasses.replace(cfg, sample_time_s=dt),
    )


@dataclass(frozen=True)
class AxisOutcome:
    """The metrics of one axis of one run, as ``coaxgcs sim --json`` gives them."""

    settling_2pct_s: float | None
    settling_5pct_s: float | None
    overshoot_pct: float | None
    steady_state_error_rad: float | None
    oscillation_amplitude_rad: float | None
    peak_input_Nm: float | None


#: A step smaller than this (rad) is no step: its settling time is undefined and not judged.
ZERO_STEP_RAD = 1e-9


def failure_causes(
    criteria: Criteria,
    axes: dict[str, AxisOutcome],
    solver_failures: int,
    diverged: bool,
    steps_rad: dict[str, float] | None = None,
) -> list[str]:
    """Why a run of one controller fails ``criteria`` (empty: it passes), in a fixed order.

    ``steps_rad`` (reference minus initial angle, per axis): on an axis without a step
    (``|step| < ZERO_STEP_RAD``) the settling criteria do not apply (no band is defined).
    """
    causes: list[str] = []
    no_step = {a for a, v in (steps_rad or {}).items() if abs(v) < ZERO_STEP_RAD}
    if diverged:
        causes.append("diverged")
    checks = (
        ("settling_5pct_s", criteria.settling_5pct_s_max),
        ("settling_2pct_s", criteria.settling_2pct_s_max),
        ("steady_state_error_rad", criteria.steady_state_error_rad_max),
        ("overshoot_pct", criteria.overshoot_pct_max),
        ("oscillation_amplitude_rad", criteria.oscillation_amplitude_rad_max),
    )
    for metric, limit in checks:
        if limit is None:
            continue
        for axis, m in axes.items():
            if metric.startswith("settling") and axis in no_step:
                continue
            value = getattr(m, metric)
            if value is None or not math.isfinite(value) or value > limit:
                causes.append(f"{metric}:{axis}")
    if criteria.solver_failures_max is not None and solver_failures > criteria.solver_failures_max:
        causes.append("solver_failures")
    return causes


def grid_points(campaign: Campaign) -> Iterator[tuple[float, ...]]:
    """The grid's points in run order (one tuple of values per point)."""
    dims = [g.values for g in campaign.grid for _ in _axes_of(g)]
    yield from itertools.product(*dims)
