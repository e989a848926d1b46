"""The console's parameter table: the vehicle's values, their known ranges, upload results.

Ranges come from the coaxgcs vehicle contract's table (:func:`coaxgcs.contract.params.table`)
when the vehicle is the coaxgcs SITL (it has the SITL's own parameters); for another vehicle
only the type is known (an integer parameter takes integers), and the vehicle's read-back is the
final word. A value refused here is never sent.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Mapping

from coaxgcs.console.state import ParamResult, ParamRow, ParamsView
from coaxgcs.contract.params import table
from coaxgcs.link.runner import is_sitl
from coaxgcs.params.client import DownloadDone, ParamValue, SetDone
from coaxgcs.wire.codec import mavlink

_INT_TYPES = {
    mavlink.MAV_PARAM_TYPE_UINT8,
    mavlink.MAV_PARAM_TYPE_INT8,
    mavlink.MAV_PARAM_TYPE_UINT16,
    mavlink.MAV_PARAM_TYPE_INT16,
    mavlink.MAV_PARAM_TYPE_UINT32,
    mavlink.MAV_PARAM_TYPE_INT32,
}


def contract_ranges() -> dict[str, tuple[float, float, str]]:
    """name -> (lo, hi, meaning) of the coaxgcs vehicle contract's parameters."""
    return {s.name: (s.lo, s.hi, s.doc) for s in table()}


def problem(row: ParamRow, value: float) -> str | None:
    """Why ``value`` may not be sent for ``row``, or None."""
    if not math.isfinite(value):
        return f"{row.name}={value} is not a finite number"
    if row.param_type in _INT_TYPES and value != round(value):
        return f"{row.name}={value:g} is not an integer"
    if not row.lo <= value <= row.hi:
        return f"{row.name}={value:g} out of range [{row.lo:g}, {row.hi:g}]"
    return None


class ParamModel:
    """Thread-safe: the job thread writes, the snapshot thread reads."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._rows: dict[str, ParamRow] = {}
        self._results: tuple[ParamResult, ...] = ()
        self._received = 0
        self._total = 0
        self._downloading = False
        self._generation = 0
        self._ranges: dict[str, tuple[float, float, str]] = {}
        self._view: ParamsView | None = None

    def _changed(self) -> None:
        self._generation += 1
        self._view = None

    def begin_download(self) -> None:
        """A download starts."""
        with self._lock:
            self._downloading = True
            self._received = 0
            self._changed()

    def progress(self, received: int, total: int) -> None:
        """Download progress (called on the link thread)."""
        self._received, self._total = received, total
        self._view = None

    def downloaded(self, done: DownloadDone, sitl: bool = False) -> None:
        """The download ended; learn the ranges when the vehicle is the coaxgcs SITL."""
        if (sitl or is_sitl(done.values)) and not self._ranges:
            self._ranges = contract_ranges()
        with self._lock:
            self._rows = {name: self._row(pv) for name, pv in sorted(done.values.items())}
            self._received, self._total = len(done.values), done.total
            self._downloading = False
            self._changed()

    def _row(self, pv: ParamValue) -> ParamRow:
        lo, hi, doc = self._ranges.get(pv.name, (-math.inf, math.inf, ""))
        return ParamRow(pv.name, pv.value, pv.param_type, lo, hi, doc)

    def row(self, name: str) -> ParamRow | None:
        """The row of ``name`` (None if the vehicle has no such parameter)."""
        return self._rows.get(name)

    def range_notes(self, values: Mapping[str, float]) -> dict[str, str]:
        """name -> a flag for each value the vehicle's parameter may not take (out of its
        range, not an integer, not finite); names the vehicle does not have are left out."""
        notes: dict[str, str] = {}
        with self._lock:
            rows = dict(self._rows)
        for name, value in values.items():
            row = rows.get(name)
            why = None if row is None else problem(row, value)
            if row is None or why is None:
                continue
            if math.isfinite(value) and not row.lo <= value <= row.hi:
                notes[name] = f"OUT OF RANGE [{row.lo:g}, {row.hi:g}]"
            else:
                notes[name] = f"INVALID: {why}"
        return notes

    def values(self) -> dict[str, float]:
        """name -> value of the downloaded table."""
        with self._lock:
            return {n: r.value for n, r in self._rows.items()}

    def check(self, values: Mapping[str, float]) -> tuple[dict[str, float], list[ParamResult]]:
        """Split ``values`` into those that may be sent and the refused ones (with why)."""
        allowed: dict[str, float] = {}
        refused: list[ParamResult] = []
        for name, value in values.items():
            row = self._rows.get(name)
            why = (
                f"{name}: the vehicle has no such parameter" if row is None else problem(row, value)
            )
            if why is None:
                allowed[name] = float(value)
            else:
                refused.append(ParamResult(name, value, None, False, f"refused here: {why}"))
        return allowed, refused

    def record_results(
        self, refused: list[ParamResult], results: Mapping[str, SetDone]
    ) -> list[ParamResult]:
        """Keep the outcome per parameter and update the table with the read-back values."""
        rows = list(refused)
        with self._lock:
            for name, done in results.items():
                rows.append(
                    ParamResult(
                        name,
                        done.requested,
                        done.actual,
                        done.ok,
                        "verified" if done.ok else done.reason,
                    )
                )
                old = self._rows.get(name)
                if old is not None and done.actual is not None:
                    self._rows[name] = ParamRow(
                        name, done.actual, old.param_type, old.lo, old.hi, old.doc
                    )
            self._results = tuple(rows)
            self._changed()
        return rows

    def view(self) -> ParamsView:
        """The table as an immutable view (rebuilt only after a change)."""
        v = self._view
        if v is None or v.received != self._received:
            with self._lock:
                v = ParamsView(
                    received=self._received,
                    total=self._total,
                    downloading=self._downloading,
                    rows=tuple(self._rows.values()),
                    results=self._results,
                    generation=self._generation,
                )
                self._view = v
        return v
