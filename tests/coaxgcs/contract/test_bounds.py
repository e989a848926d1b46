"""One MPC input bound (contract.bounds): gain upload, the SITL's on-board controller and the
off-board loop plan with the same per-axis bound, the smaller of the controller's and the
airframe's (issue 11 item 1)."""

from __future__ import annotations

import dataclasses

import numpy as np

from coaxgcs.config import load_airframe, load_controller
from coaxgcs.contract.bounds import mpc_input_bounds
from coaxgcs.params.encoding import f32
from coaxgcs.params.gains import gain_parameters
from coaxgcs.session.offboard import offboard_controller
from coaxgcs.sitl.config import load_sitl
from coaxgcs.sitl.vehicle import Vehicle


def test_the_bound_is_the_smaller_of_controller_and_airframe_per_axis() -> None:
    airframe = load_airframe()
    assert airframe.actuator.torque_limit_Nm == (4.0, 4.0, 2.0)
    cc = load_controller()
    cc = dataclasses.replace(cc, mpc=dataclasses.replace(cc.mpc, input_limit_Nm=(3.0, 9.0, 1.5)))
    assert mpc_input_bounds(airframe, cc) == (3.0, 4.0, 1.5)
    assert mpc_input_bounds(airframe, load_controller()) == (4.0, 4.0, 2.0)  # 8 N·m file


def test_gain_upload_the_sitl_and_the_offboard_loop_agree_on_the_bound() -> None:
    setup = load_sitl()
    airframe = setup.airframe
    # one axis bound by the controller file, one by the airframe, one by the airframe on yaw
    cc = dataclasses.replace(
        setup.controller,
        mpc=dataclasses.replace(setup.controller.mpc, input_limit_Nm=(3.0, 9.0, 8.0)),
    )
    want = mpc_input_bounds(airframe, cc)
    assert want == (3.0, 4.0, 2.0)
    # gain upload
    planned = gain_parameters(cc, airframe)
    assert tuple(planned[f"MPC_UMAX_{a}"] for a in "RPY") == want
    # the SITL's on-board controller, as it boots
    vehicle = Vehicle(dataclasses.replace(setup, controller=cc), seed=1)
    assert tuple(vehicle.params[f"MPC_UMAX_{a}"] for a in "RPY") == tuple(map(f32, want))
    assert vehicle.onboard is not None
    assert vehicle.onboard.config.mpc.input_limit_Nm == want
    # the off-board loop
    ground = offboard_controller(airframe, cc)
    assert np.array_equal(ground.mpc.umax, want)  # type: ignore[attr-defined]
