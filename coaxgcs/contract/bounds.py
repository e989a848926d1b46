"""The MPC input bounds a vehicle flies with, resolved once from airframe and controller files.

The controller file's ``[mpc] input_limit_Nm`` is the paper's numerical-study bound (8 N·m per
axis, docs/paper-notes.md: the paper gives none); the airframe's ``torque_limit_Nm`` is what its
actuators deliver (and the scale of an off-board command). A plan beyond the airframe's limit is
one the vehicle cannot fly, a plan beyond the controller's is one the file forbids, so the bound
is the smaller of the two, per axis. Gain upload sends it as ``MPC_UMAX_*``, the SITL's on-board
controller boots with it and the off-board loop's MPC plans with it.
"""

from __future__ import annotations

from controller.params import Airframe, ControllerConfig, Vec3


def mpc_input_bounds(airframe: Airframe, controller: ControllerConfig) -> Vec3:
    """Per axis, the smaller of the controller's input bound and the airframe's torque limit."""
    r, p, y = (
        min(float(c), float(a))
        for c, a in zip(
            controller.mpc.input_limit_Nm, airframe.actuator.torque_limit_Nm, strict=True
        )
    )
    return (r, p, y)
