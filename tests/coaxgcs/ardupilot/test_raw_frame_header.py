"""``/mavlink/raw`` records keep the sender and sequence of a frame outside the common dialect
(an ArduPilot AHRS parsed as pymavlink's UNKNOWN_163, whose own fields read 0)."""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega, common

from coaxgcs.recorder.topics import raw_frame_record


def test_unknown_message_keeps_its_frame_header() -> None:
    sender = ardupilotmega.MAVLink(None, srcSystem=7, srcComponent=9)
    sender.seq = 5
    frame = sender.ahrs_encode(0, 0, 0, 0, 0, 0, 0).pack(sender)
    parser = common.MAVLink(None)
    parser.robust_parsing = True
    (msg,) = parser.parse_buffer(frame)
    assert msg.get_type() == "UNKNOWN_163"
    _topic, rec = raw_frame_record("rx", msg)
    assert (rec["system_id"], rec["component_id"], rec["seq"]) == (7, 9, 5)
