"""Records as compact JSON: every float written with the digits its source holds, no more.

Python's ``repr`` writes a float64 in up to 17 significant digits, so a MAVLink float32 such as
``roll = 0.1f`` is logged as ``0.10000000149011612`` and a controller internal such as an ESO
estimate as ``-0.04999123456789012``. Those digits cost bytes in the file and, above all, time
in every reader (JSON decoding is most of the replay's work). Per topic, a
:class:`FloatPrecision` says what each float field holds:

- ``float32``: fields decoded from MAVLink ``float`` fields. They are written as the shortest
  decimal (at most 9 significant digits) that rounds back to the same float32, so the value the
  vehicle sent is recovered exactly (the float64 a reader parses, rounded to float32, is the
  received value bit for bit).
- ``exact``: clocks and anything that must survive unchanged: Python's ``repr`` (round-trips
  the float64 exactly).
- every other float: ``digits`` significant digits (``None``: ``exact``). For the controller's
  float64 internals :data:`CONTROLLER_DIGITS` = 10, a relative error of at most 5e-10: far
  below sensor noise (the attitude itself arrives as float32, a relative step of 6e-8), below
  OSQP's tolerances (1e-3..1e-5 absolute on these problems) and below the solve-to-solve
  variation of the MPC's outputs, so nothing an analysis computes from the log can tell.

NaN and infinities become ``null`` as before; a record holding anything else than flat numbers,
strings and ``None`` (bytes, numpy values, nested objects) takes the ``json.dumps`` path,
unchanged. Topics without a precision are encoded exactly as before.
"""

from __future__ import annotations

import json
import struct
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

#: Significant digits for float64 controller internals (relative error <= 5e-10).
CONTROLLER_DIGITS = 10

_F32 = struct.Struct("<f")
_json_str = json.encoder.encode_basestring


@dataclass(frozen=True)
class FloatPrecision:
    """How one topic's float fields are written (see the module docstring)."""

    float32: frozenset[str] = frozenset()
    exact: frozenset[str] = frozenset()
    digits: int | None = None

    def __post_init__(self) -> None:
        if self.digits is not None and not 1 <= self.digits <= 17:
            raise ValueError(f"digits must be 1..17 significant digits, got {self.digits}")


def float32_text(value: float) -> str:
    """The shortest decimal (6..9 significant digits, correctly rounded) whose float32 is
    ``value``'s float32. ``value`` is expected to be a float32 already (as pymavlink decodes
    MAVLink ``float`` fields); a float64 with more precision is rounded to float32 first."""
    pack, unpack = _F32.pack, _F32.unpack
    try:
        target = unpack(pack(value))[0]
    except OverflowError:  # beyond float32's range: not a float32, keep it whole
        return float.__repr__(value)
    for fmt in ("%.6g", "%.7g", "%.8g"):
        text = fmt % target
        if unpack(pack(float(text)))[0] == target:
            return text
    return f"{target:.9g}"  # 9 significant digits always round-trip a float32


def digits_text(value: float, digits: int) -> str:
    """``value`` to ``digits`` significant digits (relative error <= 0.5 * 10**(1 - digits))."""
    return f"{value:.{digits}g}"


class TopicEncoder:
    """Encodes one topic's records with its :class:`FloatPrecision`; ``None`` when a record
    holds a value this fast path does not write (the caller then uses ``json.dumps``)."""

    def __init__(self, precision: FloatPrecision) -> None:
        self.precision = precision
        self._keys: dict[str, str] = {}
        # Per field: 0 = exact, 1 = float32, 2 = fixed digits.
        self._kind: dict[str, int] = {}
        self._fmt = f"%.{precision.digits}g" if precision.digits is not None else ""

    def _field(self, key: str) -> int:
        p = self.precision
        if key in p.float32:
            kind = 1
        elif key in p.exact or p.digits is None:
            kind = 0
        else:
            kind = 2
        self._kind[key] = kind
        self._keys[key] = _json_str(key) + ":"
        return kind

    def __call__(self, record: Mapping[str, Any]) -> bytes | None:
        keys, kinds, fmt = self._keys, self._kind, self._fmt
        parts: list[str] = []
        for key, value in record.items():
            kind = kinds.get(key)
            if kind is None:
                if type(key) is not str:
                    return None
                kind = self._field(key)
            t = type(value)
            if t is float:
                if value - value != 0.0:  # NaN or infinity: JSON has neither
                    text = "null"
                elif kind == 2:
                    text = fmt % value
                elif kind == 1:
                    text = float32_text(value)
                else:
                    text = float.__repr__(value)
            elif t is int:
                text = int.__repr__(value)
            elif t is str:
                text = _json_str(value)
            elif value is None:
                text = "null"
            else:
                return None
            parts.append(keys[key] + text)
        return ("{" + ",".join(parts) + "}").encode()
