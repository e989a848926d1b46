"""Gain upload: ``configs/controller.toml`` into the vehicle's staged controller parameters.

What the vehicle needs is computed on the ground: the ESO gain ``L_c`` by pole placement (or the
bandwidth rule) on the airframe's model at the controller's sample time (tens of milliseconds of
scipy the vehicle should not spend), plus the MPC horizon, weights, bounds, solver settings and
the sample time. The values are uploaded with read-back verification, and only when every one of
them is verified is ``CTRL_REV`` set to a new revision, which makes the vehicle build the new
controller from the staged values and switch to it in one step. Anything less is a partial
upload: ``CTRL_REV`` is left alone (the vehicle keeps flying its previous controller) and the
staged values are put back to the snapshot taken before the upload.

The roll-back trusts no reply it did not get: on a lossy link the vehicle accepts sets whose
answers are lost, so every value tried is read back (a full download, lost values asked again)
and each that differs from the snapshot, or could not be read, is set back with read-back, for
up to :data:`ROLLBACK_ROUNDS` rounds. A staged value left behind makes the vehicle refuse to arm
(``PreArm: ... staged``), so whatever still is not confirmed is named in the report, written to
a ``.parm`` file of the snapshot values, and the one command that restores them is given.

The parameter names are the vehicle's contract (README, "MAVLink contract").
"""

from __future__ import annotations

import contextlib
import math
import queue
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from coaxgcs.contract.bounds import mpc_input_bounds
from coaxgcs.contract.params import (
    APPLY_PARAM,
    ESO_TUNE_GAIN,
    controller_parameters,
    problems,
)
from coaxgcs.contract.params import (
    eso_gain_name as eso_gain_name,  # re-exported: callers name L_c entries through gains
)
from coaxgcs.errors import ConfigError, ParameterError
from coaxgcs.params import parmfile
from coaxgcs.params.client import DownloadDone, ParamValue, SetDone
from coaxgcs.params.encoding import f32, same_value
from controller.params import Airframe, ControllerConfig, InvalidParameter, check_onboard

#: Restore rounds (each a set with read-back of what is still not confirmed) after a partial
#: upload; with the client's 5 attempts per set, 40 % loss both ways leaves a value unconfirmed
#: after all of them with a probability of about 0.64^25 (a reply needs both ways).
ROLLBACK_ROUNDS = 5
#: How long the vehicle's STATUSTEXT naming a refusal is waited for after the switch (s).
TEXT_WAIT_S = 0.05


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
    """Every staged controller parameter and its value, in upload order (not ``CTRL_REV``).

    Raises :class:`ParameterError` when the controller cannot run on board or any value is one
    the vehicle contract refuses (``contract.params.table()``): nothing is sent for those. The
    MPC input bounds are :func:`coaxgcs.contract.bounds.mpc_input_bounds`.
    """
    c = controller
    try:
        check_onboard(c)
    except InvalidParameter as exc:
        raise ParameterError(f"controller.{exc.field}: {exc.problem}") from None
    gain = eso_gain(c, airframe)
    if not np.all(np.isfinite(gain)):
        raise ParameterError("ESO gain: not finite (check the poles and the sample time)")
    planned = controller_parameters(
        c,
        airframe.rigid_body.inertia_kg_m2,
        eso_tuning=ESO_TUNE_GAIN,
        eso_gain=gain.tolist(),
        input_limit_Nm=mpc_input_bounds(airframe, c),
    )
    refused = problems({n: f32(v) for n, v in planned.items()})  # as the vehicle stores them
    if refused:
        more = f" (+{len(refused) - 3} more)" if len(refused) > 3 else ""
        raise ParameterError(
            f"the vehicle contract refuses {'; '.join(refused[:3])}{more}: nothing sent"
        )
    return planned


class ParamPort(Protocol):
    """What the upload needs from a link (:class:`coaxgcs.link.runner.LinkRunner` has it)."""

    def pull_params(
        self, timeout_s: float = ..., progress: Callable[[int, int], None] | None = ...
    ) -> DownloadDone: ...

    def set_params(
        self, values: Mapping[str, float], timeout_s: float = ...
    ) -> dict[str, SetDone]: ...

    def read_param(self, name: str, timeout_s: float = ...) -> ParamValue: ...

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
    snapshot: dict[str, float] = field(default_factory=dict)  # the staged values before
    restored: dict[str, SetDone] = field(default_factory=dict)  # rollback of a partial upload
    vehicle_messages: list[str] = field(default_factory=list)  # STATUSTEXT during the upload
    #: Values still not confirmed back at the snapshot after the roll-back: name -> what the
    #: vehicle reported last (None: never read). Empty when the roll-back succeeded.
    staged: dict[str, float | None] = field(default_factory=dict)
    #: The snapshot values of ``staged``, as a ``.parm`` file, and the command that pushes it.
    restore_file: Path | None = None
    restore_command: str | None = None
    #: CTRL_REV was set but neither its answer nor a read-back came: switched or not is unknown.
    switch_unknown: bool = False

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
                    f"vehicle kept controller revision {self.previous_revision}"
                    f"{self._rollback_outcome()}")  # fmt: skip
        if self.switch_unknown:
            return (f"all {n_ok} values verified, but whether the vehicle switched to controller "
                    f"revision {(self.previous_revision or 0) + 1} is unknown (no answer for "
                    f"{APPLY_PARAM}): read {APPLY_PARAM} before arming")  # fmt: skip
        why = "; ".join(self.vehicle_messages[-2:]) or "the vehicle did not accept the switch"
        return (f"all {n_ok} values verified but the switch was refused ({why}); vehicle kept "
                f"controller revision {self.previous_revision}"
                f"{self._rollback_outcome()}")  # fmt: skip

    def _rollback_outcome(self) -> str:
        if not self.staged:
            return ""
        shown = ", ".join(
            f"{n} (vehicle {'unread' if v is None else f'{v:g}'})" for n, v in self.staged.items()
        )
        return (f"; {len(self.staged)} values still staged (arming will be refused): {shown}; "
                f"restore with: {self.restore_command}")  # fmt: skip


def upload_gains(
    link: ParamPort,
    controller: ControllerConfig,
    airframe: Airframe,
    *,
    timeout_s: float = 120.0,
    restore_dir: Path | str | None = None,
    connect: str | None = None,
) -> GainUploadReport:
    """Upload, verify, then switch (see the module docstring). Never raises for a refusal:
    the report says what happened; :class:`ParameterError` only when the vehicle lacks the
    controller parameters altogether or stops answering before anything was sent, or when the
    controller file holds a value the vehicle contract refuses (:func:`gain_parameters`: then
    nothing is sent at all).

    ``restore_dir`` (default: the working directory) receives the ``.parm`` file of the values a
    failed roll-back could not confirm; ``connect`` is the link as the restore command spells it
    (default: the link's own endpoint)."""
    planned = gain_parameters(controller, airframe)
    texts = link.subscribe()
    try:
        report = _upload(link, planned, texts, timeout_s)
    finally:
        link.unsubscribe(texts)
    if report.staged:
        directory = Path.cwd() if restore_dir is None else Path(restore_dir)
        _write_restore(report, link, directory, connect)
    return report


def _upload(
    link: ParamPort,
    planned: dict[str, float],
    texts: queue.SimpleQueue[tuple[int, Any]],
    timeout_s: float,
) -> GainUploadReport:
    report = GainUploadReport(planned=planned)
    current = link.pull_params(timeout_s)
    held = {n: v.value for n, v in current.values.items()}
    needed = [*planned, APPLY_PARAM]
    if not current.complete:
        # Only the snapshot of what will be set matters: ask the few lost ones by name.
        for _ in range(ROLLBACK_ROUNDS):
            for name in [n for n in needed if n not in held]:
                with contextlib.suppress(ParameterError):  # lost again: the next round
                    held[name] = link.read_param(name, timeout_s).value
        if any(n not in held for n in needed):
            raise ParameterError(
                f"parameter download incomplete ({len(current.missing)} of {current.total} "
                "missing): cannot upload against an unknown vehicle state"
            )
    missing = [n for n in needed if n not in held]
    if missing:
        shown = ", ".join(missing[:6]) + (" ..." if len(missing) > 6 else "")
        raise ParameterError(
            f"the vehicle lacks {len(missing)} controller parameters ({shown}): "
            "it does not implement the coaxgcs controller contract"
        )
    previous = {n: held[n] for n in planned}
    report.snapshot = previous
    if not math.isfinite(held[APPLY_PARAM]):
        raise ParameterError(
            f"{APPLY_PARAM} reads {held[APPLY_PARAM]} on the vehicle: expected a finite "
            "controller revision"
        )
    report.previous_revision = int(held[APPLY_PARAM])
    report.results = _set_params(link, planned, timeout_s)
    if report.failed:
        report.restored, report.staged = _roll_back(link, previous, report.results, timeout_s)
        report.vehicle_messages = _drain_texts(texts)
        return report
    new_rev = report.previous_revision + 1
    outcome = _set_params(link, {APPLY_PARAM: float(new_rev)}, timeout_s)[APPLY_PARAM]
    if not outcome.ok and outcome.actual is None:
        # Every reply lost is not a refusal: the vehicle may have switched. Ask it.
        rev = _read_back(link, timeout_s).get(APPLY_PARAM)
        if rev is not None and same_value(rev, new_rev):
            outcome = SetDone(APPLY_PARAM, new_rev, rev, True, outcome.attempts, "verified")
        elif rev is None:
            # Unknown either way: putting the old values back under a controller that did
            # switch would stage them against it. Leave everything and say so.
            report.switch_unknown = True
            report.vehicle_messages = _drain_texts(texts)
            return report
    report.switched = outcome.ok
    report.revision = new_rev if outcome.ok else report.previous_revision
    # A STATUSTEXT naming a refusal travels right behind the PARAM_VALUE: collect for a moment.
    early = _drain_texts(texts, until_s=time.monotonic() + TEXT_WAIT_S)
    if not outcome.ok:
        # The vehicle kept its controller: the staged values must not stay the new ones.
        report.restored, report.staged = _roll_back(link, previous, report.results, timeout_s)
    late = _drain_texts(texts)
    report.vehicle_messages = early + [t for t in late if t not in early]
    return report


def _set_params(
    link: ParamPort, values: Mapping[str, float], timeout_s: float
) -> dict[str, SetDone]:
    """Set with read-back; outcomes the link never delivered count as unanswered sets."""
    try:
        results = link.set_params(values, timeout_s)
    except ParameterError:
        results = {}
    for name, value in values.items():
        if name not in results:
            results[name] = SetDone(name, value, None, False, 0, "no outcome before the timeout")
    return results


def _read_back(link: ParamPort, timeout_s: float) -> dict[str, float]:
    """What the vehicle holds now, as far as a download gets through (possibly incomplete)."""
    try:
        done = link.pull_params(timeout_s)
    except ParameterError:
        return {}
    return {name: v.value for name, v in done.values.items()}


def _roll_back(
    link: ParamPort,
    snapshot: Mapping[str, float],
    upload: Mapping[str, SetDone],
    timeout_s: float,
) -> tuple[dict[str, SetDone], dict[str, float | None]]:
    """Put every tried value back to ``snapshot``; the sets made and what is still unconfirmed.

    Every value tried is read back, not only those whose set was verified: a set whose replies
    were all lost may still have reached the vehicle. Each value that differs, or that the read
    did not bring, is set back with read-back (a verified set is itself a read-back), and the
    unconfirmed ones are tried again, up to :data:`ROLLBACK_ROUNDS` rounds.
    """
    # The upload's own answers first (a refusal answers with the value kept), the read over them.
    held: dict[str, float | None] = {n: r.actual for n, r in upload.items()}
    held.update(_read_back(link, timeout_s))
    todo = {n: v for n, v in snapshot.items() if not _holds(held.get(n), v)}
    restored: dict[str, SetDone] = {}
    for _ in range(ROLLBACK_ROUNDS):
        if not todo:
            break
        results = _set_params(link, todo, timeout_s)
        restored.update(results)
        for name, r in results.items():
            if r.actual is not None:
                held[name] = r.actual
        todo = {n: v for n, v in todo.items() if not results[n].ok}
    return restored, {n: held.get(n) for n in todo}


def _holds(held: float | None, want: float) -> bool:
    return held is not None and same_value(held, want)


def _write_restore(
    report: GainUploadReport, link: ParamPort, directory: Path, connect: str | None
) -> None:
    """The snapshot values of what is still staged, as a file, and the command that pushes it."""
    values = {n: v for n, v in report.snapshot.items() if n in report.staged}
    stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%SZ")
    path = directory / f"gains-restore-{stamp}.parm"
    try:
        parmfile.save(path, values, header="coaxgcs upload-gains: the values before the upload")
    except ConfigError as exc:  # the report must still say what is staged
        report.restore_command = f"(could not write {path}: {exc}) set by hand: " + ", ".join(
            f"{n} {parmfile.format_value(v)}" for n, v in values.items()
        )
        return
    report.restore_file = path
    where = connect or str(getattr(link, "endpoint", "") or "URL")
    key = " --signing-key FILE" if getattr(link, "signing_key", None) else ""
    report.restore_command = f"coaxgcs params push {path} --connect {where}{key}"


def _drain_texts(q: queue.SimpleQueue[tuple[int, Any]], until_s: float | None = None) -> list[str]:
    """The vehicle's texts queued so far; with ``until_s`` (monotonic), also those arriving
    until then (waits on the queue, not a sleep: a text is taken the moment it arrives)."""
    from coaxgcs.wire.events import StatusText

    out: list[str] = []
    while True:
        try:
            if until_s is None:
                _, event = q.get_nowait()
            else:
                _, event = q.get(timeout=max(0.0, until_s - time.monotonic()))
        except queue.Empty:
            if until_s is not None and time.monotonic() < until_s:
                continue
            return out
        if isinstance(event, StatusText) and event.text not in out:
            out.append(event.text)
