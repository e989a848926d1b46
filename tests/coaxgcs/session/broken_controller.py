"""A real ESO + MPC whose output is replaced by a bad value after some steps (fault injection)."""

from __future__ import annotations

import dataclasses

import numpy as np

from coaxgcs.session.offboard import offboard_controller
from controller.params import Airframe, ControllerConfig
from controller.types import ControlOutput, Measurement


class BrokenController:
    """After ``good_steps`` steps every output carries ``bad`` as its torque, claiming success."""

    def __init__(
        self, airframe: Airframe, cfg: ControllerConfig, good_steps: int, bad: np.ndarray
    ) -> None:
        self.inner = offboard_controller(airframe, cfg)
        self.name = "broken"
        self.sample_time_s = self.inner.sample_time_s
        self.good_steps = good_steps
        self.bad = bad
        self.n = 0

    def reset(self, x0: np.ndarray) -> None:
        self.inner.reset(x0)

    def step(self, measurement: Measurement, reference_rad: np.ndarray) -> ControlOutput:
        out = self.inner.step(measurement, reference_rad)
        self.n += 1
        if self.n > self.good_steps:
            return dataclasses.replace(out, u_Nm=self.bad.copy(), ok=True, status="solved")
        return out
