"""The on-board ESO+MPC, built only from the vehicle's parameters.

:func:`controller_config` turns the staged ``CTRL_*``/``ESO_*``/``MPC_*``/``OSQP_*``/``AF_J*``
values into a :class:`controller.params.ControllerConfig` (fields the parameters do not cover
keep the controller file's values); :func:`build_onboard` places the observer gain (unless
``ESO_TUNE = 2`` gives it explicitly) and sets up the MPC. Both raise
:class:`controller.params.InvalidParameter` naming the parameter when the values do not make a
controller, so the vehicle can refuse the change and keep the running one.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from coaxgcs.contract.params import (
    AXES,
    ESO_MEASURED,
    ESO_ROWS,
    ESO_TUNINGS,
    INITIAL_STATES,
    SS_SETS,
    eso_gain_name,
)
from controller.model import CoaxialAttitudeModel, FloatArray
from controller.params import ControllerConfig, EsoConfig, InvalidParameter
from controller.types import AttitudeController

#: The parameter (group) each ControllerConfig field comes from, to name it in refusals.
_FIELD_PARAM = {
    "sample_time_s": "CTRL_TS",
    "poles": "ESO_P*",
    "bandwidth_rad_s": "ESO_BW_*",
    "horizon": "MPC_N",
    "q_diag": "MPC_Q*",
    "r_diag": "MPC_R*",
    "s_diag": "MPC_S*",
    "input_limit_Nm": "MPC_UMAX_*",
    "steady_state_margin": "MPC_SS_MARGIN",
    "eps_abs": "OSQP_EPS_ABS",
    "eps_rel": "OSQP_EPS_REL",
    "max_iter": "OSQP_MAX_ITER",
}


@dataclass
class OnboardController:
    """A built controller and what it was built from."""

    controller: AttitudeController
    config: ControllerConfig
    eso_gain: FloatArray
    inertia_kg_m2: tuple[float, float, float]
    values: dict[str, float]  # the parameter values it was built from


def controller_config(v: Mapping[str, float], base: ControllerConfig) -> ControllerConfig:
    """The ControllerConfig the parameter values ``v`` describe, on top of ``base``."""
    try:
        poles = tuple((v[f"ESO_P{i}_RE"], v[f"ESO_P{i}_IM"]) for i in range(1, 10))
        tuning = ESO_TUNINGS[int(v["ESO_TUNE"])]
        eso = dataclasses.replace(
            base.eso,
            tuning="bandwidth" if tuning == "bandwidth" else "poles",
            poles=poles,
            bandwidth_rad_s=tuple(v[f"ESO_BW_{a}"] for a in AXES),  # type: ignore[arg-type]
            measured=ESO_MEASURED[int(v["ESO_MEAS"])],  # type: ignore[arg-type]
        )
        mpc = dataclasses.replace(
            base.mpc,
            horizon=int(v["MPC_N"]),
            q_diag=tuple(v[f"MPC_Q{i}"] for i in range(1, 7)),  # type: ignore[arg-type]
            r_diag=tuple(v[f"MPC_R{i}"] for i in range(1, 4)),  # type: ignore[arg-type]
            s_diag=tuple(v[f"MPC_S{i}"] for i in range(1, 4)),  # type: ignore[arg-type]
            input_limit_Nm=tuple(v[f"MPC_UMAX_{a}"] for a in AXES),  # type: ignore[arg-type]
            steady_state_margin=v["MPC_SS_MARGIN"],
            steady_state_set=SS_SETS[int(v["MPC_SS_SET"])],  # type: ignore[arg-type]
            initial_state=INITIAL_STATES[int(v["MPC_X0"])],  # type: ignore[arg-type]
        )
        solver = dataclasses.replace(
            base.solver,
            eps_abs=v["OSQP_EPS_ABS"],
            eps_rel=v["OSQP_EPS_REL"],
            max_iter=int(v["OSQP_MAX_ITER"]),
        )
        return dataclasses.replace(
            base, sample_time_s=v["CTRL_TS"], eso=eso, mpc=mpc, solver=solver
        )
    except InvalidParameter as exc:
        raise InvalidParameter(_FIELD_PARAM.get(exc.field, exc.field), exc.problem) from None


def _explicit_gain(v: Mapping[str, float], eso: EsoConfig) -> FloatArray:
    cols = 3 if eso.measured == "angles" else 6
    return np.array([[v[eso_gain_name(r, c)] for c in range(cols)] for r in range(ESO_ROWS)])


def build_onboard(
    v: Mapping[str, float], base: ControllerConfig, physics_rate_hz: int
) -> OnboardController:
    """Build the on-board controller from the parameter values ``v`` (slow: tens of ms)."""
    from controller.eso_mpc import EsoMpcController

    cfg = controller_config(v, base)
    ticks = cfg.sample_time_s * physics_rate_hz
    if abs(ticks - round(ticks)) > 1e-3:
        raise InvalidParameter(
            "CTRL_TS",
            f"{cfg.sample_time_s:g} s is not a multiple of the {1.0 / physics_rate_hz:g} s "
            "physics step",
        )
    inertia = (v["AF_JX"], v["AF_JY"], v["AF_JZ"])
    model = CoaxialAttitudeModel(inertia)
    if int(v["ESO_TUNE"]) == ESO_TUNINGS.index("gain"):
        gain = _explicit_gain(v, cfg.eso)
    else:
        try:
            gain = _placed_gain(inertia, cfg.sample_time_s, cfg.eso)
        except ValueError as exc:
            raise InvalidParameter("ESO_P*", str(exc)) from None
    try:
        ctrl = EsoMpcController(
            model, cfg, eso_gain=gain, use_disturbance_estimate=bool(int(v["CTRL_USE_DHAT"]))
        )
    except ValueError as exc:
        raise InvalidParameter("controller", str(exc)) from None
    return OnboardController(ctrl, cfg, np.asarray(gain, dtype=float), inertia, dict(v))


@functools.lru_cache(maxsize=8)
def _placed_gain(inertia: tuple[float, float, float], Ts: float, eso: EsoConfig) -> FloatArray:
    """The ESO gain for these values; placement takes a few hundred ms, so it is remembered."""
    from controller.eso import ExtendedStateObserver

    gain = ExtendedStateObserver.place_gain(CoaxialAttitudeModel(inertia), Ts, eso)
    gain.flags.writeable = False
    return gain


def default_eso_gain(v: Mapping[str, float], base: ControllerConfig) -> FloatArray | None:
    """The gain placed for the parameter values ``v`` (the boot values fill ``ESO_L_*``).

    None when the values do not place (the vehicle then refuses to start, naming them).
    """
    try:
        cfg = controller_config(v, base)
        return _placed_gain((v["AF_JX"], v["AF_JY"], v["AF_JZ"]), cfg.sample_time_s, cfg.eso)
    except (ValueError, InvalidParameter):
        return None
