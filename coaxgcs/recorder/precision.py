"""What the floats of each recorded topic hold, and so how many digits they are written with.

Used by the recorder's encoder (:mod:`coaxgcs.recorder.compact`). MAVLink ``float`` fields
(ATTITUDE's angles and rates, ATTITUDE_TARGET's quaternion, rates and thrust, PARAM_VALUE's
value) are float32 on the wire: written as their shortest float32 decimal, exactly. Clocks
(``vehicle_time_s``, ``run_time_s``) keep every digit. Values the ground station computes in
float64 (Euler angles from a target quaternion, the off-board loop's controller internals) get
:data:`~coaxgcs.recorder.compact.CONTROLLER_DIGITS` significant digits. A topic not listed here
is written exactly as ``json.dumps`` writes it.
"""

from __future__ import annotations

from coaxgcs.recorder.compact import CONTROLLER_DIGITS, FloatPrecision
from replay.schema import (
    ATTITUDE,
    ATTITUDE_TARGET,
    OFFBOARD_CYCLE,
    PARAM_CHANGES,
    RATES,
    SESSION_REFERENCE,
)

CLOCKS = frozenset({"vehicle_time_s", "run_time_s"})

#: Topic -> how its floats are written.
TOPIC_PRECISION: dict[str, FloatPrecision] = {
    ATTITUDE.topic: FloatPrecision(
        float32=frozenset({"roll_rad", "pitch_rad", "yaw_rad"}), exact=CLOCKS
    ),
    RATES.topic: FloatPrecision(float32=frozenset({"p_rad_s", "q_rad_s", "r_rad_s"}), exact=CLOCKS),
    ATTITUDE_TARGET.topic: FloatPrecision(
        float32=frozenset({"q_w", "q_x", "q_y", "q_z", "p_rad_s", "q_rad_s", "r_rad_s", "thrust"}),
        exact=CLOCKS,
        digits=CONTROLLER_DIGITS,  # the Euler angles, computed from the quaternion
    ),
    PARAM_CHANGES.topic: FloatPrecision(float32=frozenset({"value", "previous_value"})),
    SESSION_REFERENCE.topic: FloatPrecision(exact=CLOCKS, digits=CONTROLLER_DIGITS),
    OFFBOARD_CYCLE.topic: FloatPrecision(exact=CLOCKS, digits=CONTROLLER_DIGITS),
}
