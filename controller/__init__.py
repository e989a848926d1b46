"""Pure numerics of the coaxial attitude controller: model, ESO, steady-state MPC, baselines, sim.

No sockets, files, clocks or threads live here; the application (:mod:`coaxgcs`) builds these
objects from configuration and drives them.
"""

from controller.eso import ExtendedStateObserver
from controller.eso_mpc import EsoMpcController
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

__all__ = [
    "B_DIST",
    "C_OUT",
    "Actuator",
    "Airframe",
    "CoaxialAttitudeModel",
    "ControllerConfig",
    "DiscreteModel",
    "EsoConfig",
    "EsoMpcController",
    "ExtendedStateObserver",
    "InvalidParameter",
    "Linearization",
    "LtvMpcConfig",
    "MpcConfig",
    "MpcSolution",
    "PwmMapping",
    "RigidBody",
    "SmcConfig",
    "SolverConfig",
    "SteadyStateMPC",
    "discretize",
    "disturbance_to_acceleration",
]
