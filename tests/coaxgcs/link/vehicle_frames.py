"""Real MAVLink frames from a pretend vehicle, packed and parsed in memory (no sockets)."""

from __future__ import annotations

from typing import Any

from coaxgcs.wire.codec import mavlink


class FrameWire:
    """Packs messages as a sender with real sequence numbers and decodes them as a receiver."""

    def __init__(self, system_id: int = 1, component_id: int = 1) -> None:
        self.sender = mavlink.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
        self.receiver = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
        self.receiver.robust_parsing = True

    def carry(self, msg: Any) -> Any:
        """``msg`` as the receiver decodes it after a trip over the wire."""
        frames = self.receiver.parse_buffer(self._pack(msg)) or []
        assert len(frames) == 1
        return frames[0]

    def skip(self, n: int) -> None:
        """Lose ``n`` frames: the sender's sequence advances without the receiver hearing."""
        for _ in range(n):
            self._pack(self.heartbeat_msg())

    def _pack(self, msg: Any) -> bytes:
        buf: bytes = msg.pack(self.sender)
        self.sender.seq = (self.sender.seq + 1) % 256  # as MAVLink.send() does
        return buf

    @staticmethod
    def heartbeat_msg(armed: bool = False, custom_mode: int = 0) -> Any:
        base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (
            mavlink.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0
        )
        return mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_COAXIAL,
            mavlink.MAV_AUTOPILOT_GENERIC,
            base,
            custom_mode,
            mavlink.MAV_STATE_ACTIVE,
            3,
        )

    def heartbeat(self, **kw: Any) -> Any:
        return self.carry(self.heartbeat_msg(**kw))

    def attitude(self, t_ms: int) -> Any:
        return self.carry(mavlink.MAVLink_attitude_message(t_ms, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0))

    def ack(self, command: int, result: int) -> Any:
        return self.carry(mavlink.MAVLink_command_ack_message(command, result))
