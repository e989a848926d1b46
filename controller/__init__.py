"""Pure numerics of the coaxial attitude controller: model, ESO, steady-state MPC, baselines, sim.

No sockets, files, clocks or threads live here; the application (:mod:`coaxgcs`) builds these
objects from configuration and drives them.
"""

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
