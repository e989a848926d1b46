"""Compact float encoding: float32 fields round-trip exactly, float64 ones within 5e-10."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from coaxgcs.recorder import Recorder
from coaxgcs.recorder.compact import (
    CONTROLLER_DIGITS,
    FloatPrecision,
    TopicEncoder,
    digits_text,
    float32_text,
)
from coaxgcs.recorder.repair import read_messages
from coaxgcs.session.topics import OFFBOARD_CYCLE
from replay.mcap_reader import read_mcap
from replay.schema import ATTITUDE, TopicSpec, object_schema

#: The bound CONTROLLER_DIGITS promises: half a unit in the 10th significant digit.
REL_BOUND = 0.5 * 10.0 ** (1 - CONTROLLER_DIGITS)


def _float32_samples() -> np.ndarray:
    rng = np.random.default_rng(6)
    bits = rng.integers(0, 2**32, size=20_000, dtype=np.uint64).astype(np.uint32)
    random = bits.view(np.float32)
    random = random[np.isfinite(random)]
    typical = rng.normal(0.0, 0.3, size=5_000).astype(np.float32)  # angles, rates
    special = np.array(
        [0.0, -0.0, 0.1, -0.1, 1.0, 1540.0, 3.4028235e38, 1.17549435e-38, 1e-45, 2.0**-126],
        dtype=np.float32,
    )
    return np.concatenate([random, typical, special])


def test_float32_text_round_trips_every_float32_bit_for_bit() -> None:
    values = _float32_samples()
    texts = [float32_text(float(v)) for v in values]
    back = np.array([float(t) for t in texts]).astype(np.float32)
    assert np.array_equal(back.view(np.uint32), values.view(np.uint32))
    digits = [len(t.split("e")[0].lstrip("-").replace(".", "").lstrip("0")) for t in texts]
    assert max(digits) <= 9
    # shortest: the textbook cases, and in the range of angles, rates and PWM never longer
    # than Python's float64 repr (beyond it, %g's exponent form can cost a character or two)
    assert float32_text(float(np.float32(0.1))) == "0.1"
    assert float32_text(float(np.float32(-0.001))) == "-0.001"
    usual = [(t, v) for t, v in zip(texts, values, strict=True) if 1e-4 <= abs(v) < 1e5]
    assert len(usual) > 4000
    assert all(len(t) <= len(repr(float(v))) for t, v in usual)
    assert sum(len(t) for t, _ in usual) < 0.6 * sum(len(repr(float(v))) for _, v in usual)


def test_float64_at_controller_digits_within_the_stated_relative_error() -> None:
    rng = np.random.default_rng(7)
    values = rng.standard_normal(20_000) * 10.0 ** rng.integers(-12, 12, size=20_000)
    back = np.array([float(digits_text(float(v), CONTROLLER_DIGITS)) for v in values])
    rel = np.abs(back - values) / np.abs(values)
    assert rel.max() <= REL_BOUND
    # and not more digits than promised: some values really are rounded
    assert (rel > 0).mean() > 0.9


def test_encoder_nan_is_null_and_unusual_values_fall_back() -> None:
    enc = TopicEncoder(FloatPrecision(float32=frozenset({"a"}), digits=4))
    assert json.loads(enc({"a": math.nan, "b": math.inf, "c": 1.23456}) or b"") == {
        "a": None,
        "b": None,
        "c": 1.235,
    }
    assert enc({"x": b"\x00"}) is None  # bytes: json.dumps with base64, as before
    assert enc({"x": True}) is None
    assert json.loads(enc({"s": 'quote " and \n', "i": 3, "n": None}) or b"") == {
        "s": 'quote " and \n',
        "i": 3,
        "n": None,
    }
    with pytest.raises(ValueError, match="digits"):
        FloatPrecision(digits=0)


def test_recorder_writes_float32_exactly_and_internals_within_bound(tmp_path: Path) -> None:
    rng = np.random.default_rng(8)
    roll = rng.normal(0.0, 0.3, 500).astype(np.float32)
    internal = rng.standard_normal(500) * 10.0 ** rng.integers(-6, 4, size=500)
    vt = 30.0 + np.arange(500) / 100.0  # float64 clock, e.g. 30.010000000000002: kept whole
    path = tmp_path / "compact.mcap"
    other = TopicSpec("/test/other", "t.Other", object_schema("t.Other", {"v": {}}), "")
    # Every topic as JSON: the compact JSON encoding is what is tested (the high-rate topics
    # are Protobuf by default, tests/coaxgcs/recorder/test_protobuf.py).
    with Recorder(path, protobuf_topics=()) as rec:
        rec.register_topic(OFFBOARD_CYCLE)
        rec.register_topic(other)
        for k in range(500):
            rec.write(
                ATTITUDE.topic,
                k,
                {"vehicle_time_s": float(vt[k]), "roll_rad": float(roll[k]), "pitch_rad": 0.0,
                 "yaw_rad": math.nan},
            )  # fmt: skip
            rec.write(
                OFFBOARD_CYCLE.topic,
                k,
                {"vehicle_time_s": float(vt[k]), "d_hat_roll_rad_s2": float(internal[k]),
                 "status": "solved"},
            )  # fmt: skip
            rec.write(other.topic, k, {"v": float(internal[k])})
    content = read_mcap(path)
    att = content.topics[ATTITUDE.topic].columns
    assert np.array_equal(att["vehicle_time_s"], vt)
    assert np.array_equal(att["roll_rad"].astype(np.float32).view(np.uint32), roll.view(np.uint32))
    assert np.isnan(att["yaw_rad"]).all()
    cyc = content.topics[OFFBOARD_CYCLE.topic]
    assert np.array_equal(cyc.columns["vehicle_time_s"], vt)
    rel = np.abs(cyc.columns["d_hat_roll_rad_s2"] - internal) / np.abs(internal)
    assert rel.max() <= REL_BOUND
    assert {r["status"] for r in cyc.records} == {"solved"}
    # a topic with no precision is written exactly, as json.dumps writes it
    assert np.array_equal(content.topics[other.topic].columns["v"], internal)
    # read through another reader (json.loads per message) too
    _, _, first = next(iter(read_messages(path, ATTITUDE.topic)))
    assert np.float32(first["roll_rad"]) == roll[0]
    assert len(repr(first["roll_rad"])) <= 11  # at most 9 digits, a sign and a point
