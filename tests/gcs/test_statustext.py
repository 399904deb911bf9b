"""Chunked STATUSTEXT (MAVLink 2 id / chunk_seq) joined into whole lines, alone and as VehicleState shows them."""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.connection import Connection
from gcs.state import StateTracker
from gcs.statustext import CHUNK_CHARS, StatusTextJoiner
from tests.harness import free_udp_port

LONG = "PreArm: Param set refused: WP_SPEED: 99 is outside the allowed range [0, 20]"  # 77 characters


def chunks(text: str, text_id: int, *, system: int = 1, component: int = 1) -> list:
    codec = mavlink.MAVLink(None, srcSystem=system, srcComponent=component)
    parts = [text[i : i + CHUNK_CHARS] for i in range(0, len(text), CHUNK_CHARS)]
    if len(parts[-1]) == CHUNK_CHARS:
        parts.append("")  # a text that fills its last chunk ends with an empty one
    messages = []
    for seq, part in enumerate(parts):
        msg = mavlink.MAVLink_statustext_message(mavlink.MAV_SEVERITY_WARNING, part.encode(), text_id, seq)
        messages.append(codec.decode(bytearray(msg.pack(codec))))  # as received: parsed from the wire
    return messages


def test_chunks_are_joined_in_chunk_order_per_sender_and_id():
    joiner = StatusTextJoiner()
    first, second = chunks(LONG, 7)
    other_first, other_second = chunks(LONG.upper(), 7, component=2)  # same id, another sender
    assert joiner.feed(second) is None  # the last chunk first (reordered): not yet whole
    assert joiner.feed(other_first) is None
    assert joiner.feed(first) == LONG
    assert joiner.feed(other_second) == LONG.upper()


def test_a_text_of_exactly_one_chunk_and_an_unchunked_text():
    joiner = StatusTextJoiner()
    fifty = "x" * CHUNK_CHARS
    parts = chunks(fifty, 3)
    assert [joiner.feed(m) for m in parts] == [None, fifty]
    (plain,) = chunks("Mission start failed: no mission", 0)
    assert joiner.feed(plain) == "Mission start failed: no mission"


def test_unfinished_texts_are_bounded():
    joiner = StatusTextJoiner(max_pending=2)
    for text_id in range(1, 6):
        joiner.feed(chunks(LONG, text_id)[0])  # last chunks lost on the radio
    assert len(joiner._pending) == 2


def test_vehicle_state_shows_the_whole_line():
    with Connection(f"udpin:127.0.0.1:{free_udp_port()}", heartbeat=False) as conn:
        tracker = StateTracker(conn, 1)
        for msg in chunks(LONG, 9):
            tracker.handle(msg)
        tracker.close()
    assert [(m.severity, m.text) for m in tracker.snapshot().messages] == [("WARNING", LONG)]
