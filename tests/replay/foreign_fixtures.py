"""Other autopilots' logs, written by the tests themselves: .tlog (pymavlink frames), DataFlash
.bin (FMT records and messages, as ArduPilot writes them) and PX4 .ulg (the ULog format)."""

from __future__ import annotations

import math
import struct
from pathlib import Path

import numpy as np

from coaxgcs.wire.codec import mavlink
from tests.replay.helpers import roll_flight

BOOT_UNIX_S = 1_765_000_000.0


def flight(rate_hz: float = 50.0) -> dict[str, np.ndarray]:
    """The roll-step flight the three writers record (vehicle time from 20 s after boot)."""
    t, ref, roll, rate = roll_flight((0.1, -0.1, 0.2), hold_s=2.0, rate_hz=rate_hz)
    pwm = np.rint(np.clip(1540 + 4000 * (ref - roll), 1000, 2000))
    return {"t": t + 20.0, "ref": ref, "roll": roll, "rate": rate, "pwm": pwm}


def _quat(roll: float) -> list[float]:
    return [math.cos(roll / 2), math.sin(roll / 2), 0.0, 0.0]


def write_tlog(path: Path, f: dict[str, np.ndarray]) -> None:
    """ATTITUDE, ATTITUDE_TARGET and SERVO_OUTPUT_RAW from the vehicle, SET_ATTITUDE_TARGET from
    the ground, each record an 8-byte big-endian µs timestamp and the frame."""
    vehicle = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    ground = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    with path.open("wb") as out:

        def put(unix_s: float, msg: mavlink.MAVLink_message, mav: mavlink.MAVLink) -> None:
            out.write(struct.pack(">Q", int(unix_s * 1e6)) + msg.pack(mav))

        for k, t in enumerate(f["t"]):
            ms = int(np.rint(t * 1000))
            rx = BOOT_UNIX_S + t + 0.003
            put(
                rx - 0.002,
                mavlink.MAVLink_set_attitude_target_message(
                    ms, 1, 1, 0b111, _quat(float(f["ref"][k])), 0, 0, 0, 0.5
                ),
                ground,
            )
            put(
                rx,
                mavlink.MAVLink_attitude_message(
                    ms, f["roll"][k], 0.0, 0.0, f["rate"][k], 0.0, 0.0
                ),
                vehicle,
            )
            put(
                rx,
                mavlink.MAVLink_attitude_target_message(
                    ms, 0b111, _quat(float(f["ref"][k])), 0.0, 0.0, 0.0, 0.5
                ),
                vehicle,
            )
            servos = [int(f["pwm"][k]), 1540, 1540] + [0] * 13
            put(rx, mavlink.MAVLink_servo_output_raw_message(int(t * 1e6), 0, *servos), vehicle)


_FMT = struct.Struct("<BBB BB4s16s64s")


def _fmt(type_id: int, name: str, fmt: str, columns: str) -> bytes:
    sizes = {"Q": 8, "I": 4, "f": 4, "H": 2, "h": 2, "c": 2, "C": 2}
    length = 3 + sum(sizes[c] for c in fmt)
    return _FMT.pack(
        0xA3, 0x95, 0x80, type_id, length, name.encode(), fmt.encode(), columns.encode()
    )


def write_dataflash(path: Path, f: dict[str, np.ndarray]) -> None:
    """FMT records for ATT, RATE, RCOU, then the messages (angles in degrees, as ArduPilot)."""
    deg = 180.0 / math.pi
    att, rate, rcou = 0x40, 0x41, 0x42
    with path.open("wb") as out:
        out.write(_fmt(att, "ATT", "Qffffff", "TimeUS,DesRoll,Roll,DesPitch,Pitch,DesYaw,Yaw"))
        out.write(_fmt(rate, "RATE", "Qffffff", "TimeUS,RDes,R,PDes,P,YDes,Y"))
        out.write(
            _fmt(rcou, "RCOU", "Q" + "H" * 14, "TimeUS," + ",".join(f"C{i}" for i in range(1, 15)))
        )
        for k, t in enumerate(f["t"]):
            us = int(np.rint(t * 1e6))
            head = bytes([0xA3, 0x95])
            out.write(
                head
                + struct.pack(
                    "<BQffffff", att, us, f["ref"][k] * deg, f["roll"][k] * deg, 0, 0, 0, 0
                )
            )
            out.write(
                head + struct.pack("<BQffffff", rate, us, 0.0, f["rate"][k] * deg, 0, 0, 0, 0)
            )
            out.write(
                head + struct.pack("<BQ14H", rcou, us, int(f["pwm"][k]), 1540, 1540, *([0] * 11))
            )


def write_dataflash_copter31(path: Path, f: dict[str, np.ndarray]) -> None:
    """ArduCopter 3.1's layout: ATT without a time field (``RollIn``, ``Roll`` ... in
    centidegrees, format ``cccccCC``), RCOU dated by ``TimeMS`` with ``Chan1..Chan8``, each
    ATT written just after the RCOU of its instant (pymavlink dates it by that RCOU)."""
    cdeg = 18000.0 / math.pi
    att, rcou = 0x40, 0x42
    with path.open("wb") as out:
        out.write(_fmt(att, "ATT", "cccccCC", "RollIn,Roll,PitchIn,Pitch,YawIn,Yaw,NavYaw"))
        out.write(
            _fmt(rcou, "RCOU", "I" + "h" * 8, "TimeMS," + ",".join(f"Chan{i}" for i in range(1, 9)))
        )
        head = bytes([0xA3, 0x95])
        for k, t in enumerate(f["t"]):
            ms = int(np.rint(t * 1e3))
            pwm = (int(f["pwm"][k]), 1540, 1540, 0, 0, 0, 0, 0)
            out.write(head + struct.pack("<BI8h", rcou, ms, *pwm))
            ref, roll = (int(np.rint(f[c][k] * cdeg)) for c in ("ref", "roll"))
            out.write(head + struct.pack("<B5h2H", att, ref, roll, 0, 0, 0, 0, 0))


def _ulog_msg(kind: bytes, payload: bytes) -> bytes:
    return struct.pack("<HB", len(payload), kind[0]) + payload


def write_ulog(path: Path, f: dict[str, np.ndarray], *, old_rates: bool = False) -> None:
    """A ULog (version 1) with the PX4 topics the reader uses, timestamps in µs since boot.

    ``old_rates``: as older PX4 logged them, the body rates in ``vehicle_attitude``
    (``rollspeed`` ...) and no ``vehicle_angular_velocity`` topic."""
    att_fields = "float rollspeed;float pitchspeed;float yawspeed;" if old_rates else ""
    formats = {
        "vehicle_attitude": (
            f"uint64_t timestamp;{att_fields}float[4] q;",
            "<Q3f4f" if old_rates else "<Q4f",
        ),
        "vehicle_angular_velocity": ("uint64_t timestamp;float[3] xyz;", "<Q3f"),
        "vehicle_attitude_setpoint": ("uint64_t timestamp;float[4] q_d;", "<Q4f"),
        "vehicle_rates_setpoint": ("uint64_t timestamp;float roll;float pitch;float yaw;", "<Q3f"),
        "actuator_outputs": ("uint64_t timestamp;uint32_t noutputs;float[16] output;", "<QI16f"),
    }
    with path.open("wb") as out:
        out.write(b"ULog\x01\x12\x35" + bytes([1]) + struct.pack("<Q", int(f["t"][0] * 1e6)))
        out.write(_ulog_msg(b"B", bytes(16) + struct.pack("<3Q", 0, 0, 0)))
        for name, (fields, _) in formats.items():
            out.write(_ulog_msg(b"F", f"{name}:{fields}".encode()))
        for msg_id, name in enumerate(formats):
            out.write(_ulog_msg(b"A", struct.pack("<BH", 0, msg_id) + name.encode()))
        for k, t in enumerate(f["t"]):
            us = int(np.rint(t * 1e6))
            q, qd = _quat(float(f["roll"][k])), _quat(float(f["ref"][k]))
            rows = [
                (us, f["rate"][k], 0.0, 0.0, *q) if old_rates else (us, *q),
                (us, f["rate"][k], 0.0, 0.0),
                (us, *qd),
                (us, 0.0, 0.0, 0.0),
                (us, 3, f["pwm"][k], 1540.0, 1540.0, *([0.0] * 13)),
            ]
            for msg_id, ((_, pack), row) in enumerate(zip(formats.values(), rows, strict=True)):
                if old_rates and msg_id == 1:
                    continue  # no vehicle_angular_velocity messages in an older log
                out.write(_ulog_msg(b"D", struct.pack("<H", msg_id) + struct.pack(pack, *row)))
