"""The MCAP topics a flight-test session adds to the link's (``replay.schema.TOPICS``).

Same conventions as :mod:`replay.schema`: JSON, flat objects, units in field names,
``vehicle_time_s`` on the vehicle's clock (for records the ground station makes, the vehicle
time estimated from the latest ATTITUDE: its ``time_boot_ms`` plus the time since it arrived).
Step marks and aborts go to the shared ``/events`` topic with extra fields (see
:func:`coaxgcs.session.runner.mark_record`).
"""

from __future__ import annotations

from replay.schema import TopicSpec, integer, number, object_schema, optional_number, string

_AX = ("roll", "pitch", "yaw")
_RATE = ("p", "q", "r")

REFERENCE = TopicSpec(
    topic="/session/reference",
    schema_name="coaxgcs.Reference",
    description=(
        "the card's attitude reference, streamed (on-board) or used by the loop (off-board)"
    ),
    schema=object_schema(
        "coaxgcs.Reference",
        {
            "vehicle_time_s": number("vehicle clock (estimated), seconds since its boot"),
            "run_time_s": number("seconds since the vehicle reported armed"),
            **{f"{ax}_rad": number(f"{ax} reference") for ax in _AX},
        },
    ),
)


def _cycle_properties() -> dict[str, dict[str, object]]:
    props: dict[str, dict[str, object]] = {
        "vehicle_time_s": number("vehicle clock of the ATTITUDE sample this cycle answers"),
        "run_time_s": number("seconds since the vehicle reported armed"),
        "sent": integer("1 when the command went out, 0 when it was held back (see reason)"),
        "reason": string("empty when sent; else why not (stale: ..., guard: ...)"),
        "latency_s": number("ATTITUDE received -> command ready"),
        "solve_time_s": number("QP solve time"),
        "status": string("solver status, or the fallback's reason"),
        "ok": integer("1 when the MPC solved, 0 when the command is the fallback"),
    }
    for i, ax in enumerate(_AX):
        props[f"reference_{ax}_rad"] = number(f"{ax} reference")
        props[f"u_{ax}_Nm"] = optional_number(f"{ax} torque command")
        props[f"control_{ax}_norm"] = optional_number(f"{ax} control sent, u / AF_TLIM, [-1, 1]")
        props[f"expected_pwm_{ax}_us"] = optional_number(f"servo {i + 1} PWM the command maps to")
        props[f"d_hat_{ax}_rad_s2"] = optional_number(f"ESO disturbance estimate, {ax}")
        props[f"x_s_{ax}_rad"] = optional_number(f"artificial steady state, {ax}")
        props[f"x_s_{_RATE[i]}_rad_s"] = optional_number(f"artificial steady state, {_RATE[i]}")
        props[f"u_s_{ax}_Nm"] = optional_number(f"artificial steady input, {ax}")
        props[f"y_s_{ax}_rad"] = optional_number(f"artificial steady output, {ax}")
        props[f"expected_{_RATE[i]}_rad_s"] = optional_number(
            f"the plan's next {_RATE[i]} (Figure 9's expected rate)"
        )
    return props


OFFBOARD_CYCLE = TopicSpec(
    topic="/offboard/cycle",
    schema_name="coaxgcs.OffboardCycle",
    description="one off-board control cycle: latency, solver, ESO and MPC internals, command",
    schema=object_schema("coaxgcs.OffboardCycle", _cycle_properties()),
)

SESSION_TOPICS = (REFERENCE, OFFBOARD_CYCLE)
