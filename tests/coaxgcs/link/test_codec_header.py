"""``message_header`` reads a frame's header once (the link's loss counting and the raw record
both ask), and a message packed again (a re-sent command) is read anew, not from the first."""

from __future__ import annotations

from coaxgcs.wire.codec import FrameHeader, mavlink, message_header


def test_the_header_is_read_once_per_frame_and_again_after_a_new_pack() -> None:
    mav = mavlink.MAVLink(None, srcSystem=3, srcComponent=4)
    msg = mavlink.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
    mav.seq = 7
    msg.pack(mav)
    first = message_header(msg)
    assert first == FrameHeader(3, 4, 7, 76)
    assert message_header(msg) is first  # kept, not parsed again
    mav.seq = 8
    msg.pack(mav)  # sent again: a new frame with a new sequence number
    assert message_header(msg) == FrameHeader(3, 4, 8, 76)


def test_a_received_frame_and_bad_data() -> None:
    sender = mavlink.MAVLink(None, srcSystem=9, srcComponent=1)
    sender.seq = 200
    frame = mavlink.MAVLink_attitude_message(5, 0, 0, 0, 0, 0, 0).pack(sender)
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    got = parser.parse_buffer(frame)
    assert got is not None
    assert message_header(got[0]) == FrameHeader(9, 1, 200, 30)
    broken = bytearray(frame)
    broken[-1] ^= 0xFF  # bad CRC
    bad = mavlink.MAVLink(None)
    bad.robust_parsing = True
    out = bad.parse_buffer(bytes(broken))
    assert out is not None and out[0].get_type() == "BAD_DATA"
    assert message_header(out[0]) is None
    assert message_header(out[0]) is None  # kept as None too
