"""Long STATUSTEXTs split as MAVLink 2 carries them (``usvcore.text_chunks``), and joined back by the shore's
joiner (``gcs.statustext``)."""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.statustext import StatusTextJoiner
from usvcore.text_chunks import STATUSTEXT_CHUNK, TextChunker


def test_a_short_text_goes_alone_with_id_0():
    assert TextChunker().parts("hold") == [(0, 0, b"hold")]
    assert TextChunker().parts("") == [(0, 0, b"")]


def test_a_long_text_is_split_in_50_byte_chunks_sharing_a_fresh_id():
    chunker = TextChunker()
    text = "waypoint 3 skipped: 6100 m from home; " * 4  # 152 bytes
    parts = chunker.parts(text)
    assert [seq for _, seq, _ in parts] == [0, 1, 2, 3]
    assert {i for i, _, _ in parts} == {1}
    assert all(len(chunk) == STATUSTEXT_CHUNK for _, _, chunk in parts[:-1])
    assert b"".join(chunk for _, _, chunk in parts) == text.encode()
    assert {i for i, _, _ in chunker.parts(text)} == {2}, "the next long text has the next id"


def test_ids_wrap_past_65535_and_never_use_0():
    chunker = TextChunker()
    chunker._last_id = 0xFFFF
    assert {i for i, _, _ in chunker.parts("x" * 60)} == {1}


def test_the_shores_joiner_makes_the_chunks_whole_again():
    text = "companion: engaged (yaw-rate, MPC horizon 40 steps): items 2..7, 6 waypoints; waypoint 3 skipped"
    sender, receiver = mavlink.MAVLink(None, srcSystem=1, srcComponent=191), mavlink.MAVLink(None)
    joiner, whole = StatusTextJoiner(), []
    for text_id, seq, chunk in TextChunker().parts(text):
        msg = mavlink.MAVLink_statustext_message(mavlink.MAV_SEVERITY_INFO, chunk, text_id, seq)
        whole += [t for t in [joiner.feed(receiver.parse_char(msg.pack(sender)))] if t]
    assert whole == [text]
