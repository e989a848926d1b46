"""Pure numerics of the coaxial attitude controller: model, ESO, steady-state MPC, baselines, sim.

No sockets, files, clocks or threads live here; the application (:mod:`coaxgcs`) builds these
objects from configuration and drives them.

The public names are imported on first use (PEP 562 module ``__getattr__``), so importing one
submodule (``controller.quaternion``, ``controller.metrics``) does not load the solvers and
scipy.signal behind the others.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from controller.disturbance import (
        BandLimitedGust,
        ConstantDisturbance,
        Disturbance,
        SineDisturbance,
        SumDisturbance,
        paper_disturbance,
    )
    from controller.eso import ExtendedStateObserver
    from controller.eso_mpc import EsoMpcController
    from controller.ltv_mpc import EsoLtvMpcController, LtvTrackingMpc
    from controller.model import (
        B_DIST,
        C_OUT,
        CoaxialAttitudeModel,
        DiscreteModel,
        Linearization,
        discretize,
        disturbance_to_acceleration,
    )
    from controller.mpc import MpcSolution, SteadyStateMPC
    from controller.params import (
        Actuator,
        Airframe,
        ControllerConfig,
        EsoConfig,
        InvalidParameter,
        LtvMpcConfig,
        MpcConfig,
        PwmMapping,
        RigidBody,
        SmcConfig,
        SolverConfig,
    )
    from controller.scenario import DisturbanceSpec, Scenario
    from controller.sim import SimResult, build_controller, run_scenario, simulate
    from controller.smc import SlidingModeController

#: Public name -> the submodule that defines it.
_SOURCES: dict[str, str] = {
    "BandLimitedGust": "controller.disturbance",
    "ConstantDisturbance": "controller.disturbance",
    "Disturbance": "controller.disturbance",
    "SineDisturbance": "controller.disturbance",
    "SumDisturbance": "controller.disturbance",
    "paper_disturbance": "controller.disturbance",
    "ExtendedStateObserver": "controller.eso",
    "EsoMpcController": "controller.eso_mpc",
    "EsoLtvMpcController": "controller.ltv_mpc",
    "LtvTrackingMpc": "controller.ltv_mpc",
    "B_DIST": "controller.model",
    "C_OUT": "controller.model",
    "CoaxialAttitudeModel": "controller.model",
    "DiscreteModel": "controller.model",
    "Linearization": "controller.model",
    "discretize": "controller.model",
    "disturbance_to_acceleration": "controller.model",
    "MpcSolution": "controller.mpc",
    "SteadyStateMPC": "controller.mpc",
    "Actuator": "controller.params",
    "Airframe": "controller.params",
    "ControllerConfig": "controller.params",
    "EsoConfig": "controller.params",
    "InvalidParameter": "controller.params",
    "LtvMpcConfig": "controller.params",
    "MpcConfig": "controller.params",
    "PwmMapping": "controller.params",
    "RigidBody": "controller.params",
    "SmcConfig": "controller.params",
    "SolverConfig": "controller.params",
    "DisturbanceSpec": "controller.scenario",
    "Scenario": "controller.scenario",
    "SimResult": "controller.sim",
    "build_controller": "controller.sim",
    "run_scenario": "controller.sim",
    "simulate": "controller.sim",
    "SlidingModeController": "controller.smc",
}

__all__ = [
    "B_DIST",
    "C_OUT",
    "Actuator",
    "Airframe",
    "BandLimitedGust",
    "CoaxialAttitudeModel",
    "ConstantDisturbance",
    "ControllerConfig",
    "DiscreteModel",
    "Disturbance",
    "DisturbanceSpec",
    "EsoConfig",
    "EsoLtvMpcController",
    "EsoMpcController",
    "ExtendedStateObserver",
    "InvalidParameter",
    "Linearization",
    "LtvMpcConfig",
    "LtvTrackingMpc",
    "MpcConfig",
    "MpcSolution",
    "PwmMapping",
    "RigidBody",
    "Scenario",
    "SimResult",
    "SineDisturbance",
    "SlidingModeController",
    "SmcConfig",
    "SolverConfig",
    "SteadyStateMPC",
    "SumDisturbance",
    "build_controller",
    "discretize",
    "disturbance_to_acceleration",
    "paper_disturbance",
    "run_scenario",
    "simulate",
]


def __getattr__(name: str) -> Any:
    """Import a public name's submodule on first use (PEP 562) and cache the name here."""
    source = _SOURCES.get(name)
    if source is None:
        raise AttributeError(f"module 'controller' has no attribute {name!r}")
    value = getattr(importlib.import_module(source), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
