"""Gain upload: ``configs/controller.toml`` into the vehicle's staged controller parameters.

What the vehicle needs is computed on the ground: the ESO gain ``L_c`` by pole placement (or the
bandwidth rule) on the airframe's model at the controller's sample time (tens of milliseconds of
scipy the vehicle should not spend), plus the MPC horizon, weights, bounds, solver settings and
the sample time. The values are uploaded with read-back verification, and only when every one of
them is verified is ``CTRL_REV`` set to a new revision, which makes the vehicle build the new
controller from the staged values and switch to it in one step. Anything less is a partial
upload: ``CTRL_REV`` is left alone (the vehicle keeps flying its previous controller) and the
staged values already changed are put back to what they were.

The parameter names are the vehicle's contract (README, "MAVLink contract").
"""

from __future__ import annotations

import queue
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from coaxgcs.errors import ParameterError
from coaxgcs.params.client import DownloadDone, SetDone
from coaxgcs.params.encoding import same_value
from controller.params import Airframe, ControllerConfig

AXES = ("R", "P", "Y")
ESO_ROWS = 9
ESO_COLS = 6
#: ESO_TUNE values: the vehicle places poles itself, uses a bandwidth rule, or takes L_c as given.
ESO_TUNE_GAIN = 2
APPLY_PARAM = "CTRL_REV"
_MEASURED = ("angles", "angles_and_rates")
_SS_SETS = ("linearized", "exact")
_INITIAL = ("auto", "measured", "estimated")


def eso_gain_name(row: int, col: int) -> str:
    """The parameter holding ``L_c[row, col]``."""
    return f"ESO_L_{row}_{col}"


def eso_gain(controller: ControllerConfig, airframe: Airframe) -> np.ndarray:
    """``L_c`` (9 x 3, or 9 x 6 with rates measured) for the airframe's model at ``Ts``."""
    from controller.eso import ExtendedStateObserver
    from controller.model import CoaxialAttitudeModel

    model = CoaxialAttitudeModel.from_rigid_body(airframe.rigid_body)
    try:
        gain = ExtendedStateObserver.place_gain(model, controller.sample_time_s, controller.eso)
    except ValueError as exc:
        raise ParameterError(f"ESO gain: {exc}") from None
    return np.asarray(gain, dtype=float)


def gain_parameters(controller: ControllerConfig, airframe: Airframe) -> dict[str, float]:
    """Every staged controller parameter and its value, in upload order (not ``CTRL_REV``)."""
    c = controller
    gain = eso_gain(c, airframe)
    if not np.all(np.isfinite(gain)):
        raise ParameterError("ESO gain: not finite (check the poles and the sample time)")
    values: dict[str, float] = {
        "CTRL_TS": c.sample_time_s,
        "ESO_TUNE": float(ESO_TUNE_GAIN),
        "ESO_MEAS": float(_MEASURED.index(c.eso.measured)),
    }
    for i, (re, im) in enumerate(c.eso.poles, start=1):
        values[f"ESO_P{i}_RE"] = re
        values[f"ESO_P{i}_IM"] = im
    for axis, bw in zip(AXES, c.eso.bandwidth_rad_s, strict=True):
        values[f"ESO_BW_{axis}"] = bw
    for r in range(ESO_ROWS):
        for col in range(ESO_COLS):
            # Columns the measurement set does not use are zeroed, so the table says what flies.
            values[eso_gain_name(r, col)] = float(gain[r, col]) if col < gain.shape[1] else 0.0
    values["MPC_N"] = float(c.mpc.horizon)
    for i, q in enumerate(c.mpc.q_diag, start=1):
        values[f"MPC_Q{i}"] = q
    for i, r_ in enumerate(c.mpc.r_diag, start=1):
        values[f"MPC_R{i}"] = r_
    for i, s_ in enumerate(c.mpc.s_diag, start=1):
        values[f"MPC_S{i}"] = s_
    for axis, lim in zip(AXES, c.mpc.input_limit_Nm, strict=True):
        values[f"MPC_UMAX_{axis}"] = lim
    values["MPC_SS_MARGIN"] = c.mpc.steady_state_margin
    values["MPC_SS_SET"] = float(_SS_SETS.index(c.mpc.steady_state_set))
    values["MPC_X0"] = float(_INITIAL.index(c.mpc.initial_state))
    values["OSQP_EPS_ABS"] = c.solver.eps_abs
    values["OSQP_EPS_REL"] = c.solver.eps_rel
    values["OSQP_MAX_ITER"] = float(c.solver.max_iter)
    for name, j in zip(("AF_JX", "AF_JY", "AF_JZ"), airframe.rigid_body.inertia_kg_m2, strict=True):
        values[name] = j
    return values


class ParamPort(Protocol):
    """What the upload needs from a link (:class:`coaxgcs.link.runner.LinkRunner` has it)."""

    def pull_params(
        self, timeout_s: float = ..., progress: Callable[[int, int], None] | None = ...
    ) -> DownloadDone: ...

    def set_params(
        self, values: Mapping[str, float], timeout_s: float = ...
    ) -> dict[str, SetDone]: ...

    def subscribe(self) -> queue.SimpleQueue[tuple[int, Any]]: ...

    def unsubscribe(self, q: queue.SimpleQueue[tuple[int, Any]]) -> None: ...


@dataclass
class GainUploadReport:
    """What a gain upload did."""

    planned: dict[str, float]
    results: dict[str, SetDone] = field(default_factory=dict)
    switched: bool = False
    revision: int | None = None  # the CTRL_REV the vehicle runs after the upload
    previous_revision: int | None = None
    restored: dict[str, SetDone] = field(default_factory=dict)  # rollback of a partial upload
    vehicle_messages: list[str] = field(default_factory=list)  # STATUSTEXT during the upload

    @property
    def failed(self) -> list[SetDone]:
        """The sets that were not verified."""
        return [r for r in self.results.values() if not r.ok]

    @property
    def ok(self) -> bool:
        """Every value verified and the vehicle switched to the new controller."""
        return self.switched and not self.failed

    def summary(self) -> str:
        """One line: what happened."""
        n_ok = sum(r.ok for r in self.results.values())
        if self.ok:
            return (f"uploaded and verified {n_ok}/{len(self.planned)} parameters; vehicle "
                    f"switched to controller revision {self.revision}")  # fmt: skip
        if self.failed:
            names = "; ".join(r.describe() for r in self.failed[:5])
            more = f" (+{len(self.failed) - 5} more)" if len(self.failed) > 5 else ""
            return (f"partial upload: {n_ok}/{len(self.planned)} verified, failed: {names}{more}; "
                    f"vehicle kept controller revision {self.previous_revision}")  # fmt: skip
        why = "; ".join(self.vehicle_messages[-2:]) or "the vehicle did not accept the switch"
        return (f"all {n_ok} values verified but the switch was refused ({why}); vehicle kept "
                f"controller revision {self.previous_revision}")  # fmt: skip


def upload_gains(
    link: ParamPort,
    controller: ControllerConfig,
    airframe: Airframe,
    *,
    timeout_s: float = 120.0,
) -> GainUploadReport:
    """Upload, verify, then switch (see the module docstring). Never raises for a refusal:
    the report says what happened; :class:`ParameterError` only when the vehicle lacks the
    controller parameters altogether or stops answering."""
    planned = gain_parameters(controller, airframe)
    texts = link.subscribe()
    try:
        return _upload(link, planned, texts, timeout_s)
    finally:
        link.unsubscribe(texts)


def _upload(
    link: ParamPort,
    planned: dict[str, float],
    texts: queue.SimpleQueue[tuple[int, Any]],
    timeout_s: float,
) -> GainUploadReport:
    report = GainUploadReport(planned=planned)
    current = link.pull_params(timeout_s)
    if not current.complete:
        raise ParameterError(
            f"parameter download incomplete ({len(current.missing)} of {current.total} missing): "
            "cannot upload against an unknown vehicle state"
        )
    missing = [n for n in [*planned, APPLY_PARAM] if n not in current.values]
    if missing:
        shown = ", ".join(missing[:6]) + (" ..." if len(missing) > 6 else "")
        raise ParameterError(
            f"the vehicle lacks {len(missing)} controller parameters ({shown}): "
            "it does not implement the coaxgcs controller contract"
        )
    previous = {n: current.values[n].value for n in planned}
    report.previous_revision = int(current.values[APPLY_PARAM].value)
    report.results = link.set_params(planned, timeout_s)
    if report.failed:
        changed = {
            n: previous[n]
            for n, r in report.results.items()
            if r.ok and not same_value(previous[n], planned[n])
        }
        if changed:
            report.restored = link.set_params(changed, timeout_s)
        report.vehicle_messages = _drain_texts(texts)
        return report
    new_rev = report.previous_revision + 1
    outcome = link.set_params({APPLY_PARAM: float(new_rev)}, timeout_s)[APPLY_PARAM]
    report.switched = outcome.ok
    report.revision = new_rev if outcome.ok else report.previous_revision
    time.sleep(0.05)  # a STATUSTEXT naming a refusal travels right behind the PARAM_VALUE
    report.vehicle_messages = _drain_texts(texts)
    return report


def _drain_texts(q: queue.SimpleQueue[tuple[int, Any]]) -> list[str]:
    from coaxgcs.link.events import StatusText

    out: list[str] = []
    while True:
        try:
            _, event = q.get_nowait()
        except queue.Empty:
            return out
        if isinstance(event, StatusText) and event.text not in out:
            out.append(event.text)
