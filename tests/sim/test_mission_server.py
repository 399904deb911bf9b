"""MissionServer protocol state machine with a fake clock and a recording sender: one test per path of the spec
(https://mavlink.io/en/services/mission.html). Messages go through a real MAVLink pack/parse so source ids and
field types are those a link delivers."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim.mission_server import (
    ALL_LINKS,
    DEFAULT_ITEM_TIMEOUT_S,
    DEFAULT_MAX_RETRIES,
    DEFAULT_UPLOAD_TIMEOUT_S,
    FENCE,
    MISSION,
    RALLY,
    MissionServer,
    MissionStore,
    MissionStoreError,
    UploadEnd,
)
from tests.sim.mission_rig import GCS, GCS_COMP, HOME, FakeClock, Rig, count, upload, waypoint, wire
from usvcore.mission import MissionItem


# --- upload ---------------------------------------------------------------------------------------------------
def test_upload_requests_each_item_from_the_uploader_and_acks_accepted():
    rig = Rig()
    items = [waypoint(0), waypoint(1, 47.61), waypoint(2, 47.62)]
    rig.feed(count(3))
    for item in items:
        link, request = rig.take()[-1]
        assert link == "gcs" and request.get_type() == "MISSION_REQUEST_INT"
        assert (request.target_system, request.target_component, request.seq) == (GCS, GCS_COMP, item.seq)
        rig.feed(item.to_int_message(1, 1))
    acks = [m for _, m in rig.sent if m.get_type() == "MISSION_ACK"]
    assert len(acks) == 1 and acks[0].type == mavlink.MAV_MISSION_ACCEPTED
    assert (acks[0].target_system, acks[0].target_component) == (GCS, GCS_COMP)
    assert [round(i.x, 7) for i in rig.store.mission] == [47.6, 47.61, 47.62]
    assert rig.store.version == 1 and rig.changes == 1
    assert rig.server.last_upload_end is UploadEnd.ACCEPTED


def test_deprecated_mission_item_switches_requests_to_mission_request():
    rig = Rig()
    rig.feed(count(2))
    rig.feed(waypoint(0, frame=mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT).to_float_message(1, 1))
    assert rig.last().get_type() == "MISSION_REQUEST" and rig.last().seq == 1
    rig.feed(waypoint(1, frame=mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT).to_float_message(1, 1))
    assert rig.last_ack().type == mavlink.MAV_MISSION_ACCEPTED
    assert len(rig.store.mission) == 2


def test_only_the_requested_item_is_taken_others_get_invalid_sequence_and_the_upload_goes_on():
    """As ArduPilot's MissionItemProtocol::handle_mission_item: a duplicate, an item ahead of the request or past
    the count is answered MISSION_ACK INVALID_SEQUENCE, dropped, and not answered with a new request."""
    rig = Rig()
    rig.feed(count(3))
    rig.feed(waypoint(0).to_int_message(1, 1))
    assert rig.last().get_type() == "MISSION_REQUEST_INT" and rig.last().seq == 1
    for stray in (waypoint(0), waypoint(2, 47.62), waypoint(5)):  # a duplicate, one ahead, one past the count
        sent = len(rig.sent)
        rig.feed(stray.to_int_message(1, 1))
        assert [m.get_type() for _, m in rig.sent[sent:]] == ["MISSION_ACK"]
        assert rig.last_ack().type == mavlink.MAV_MISSION_INVALID_SEQUENCE and rig.server.upload_in_progress
    rig.feed(waypoint(1, 47.61).to_int_message(1, 1))
    assert rig.last().get_type() == "MISSION_REQUEST_INT" and rig.last().seq == 2
    rig.feed(waypoint(2, 47.62).to_int_message(1, 1))
    assert rig.last_ack().type == mavlink.MAV_MISSION_ACCEPTED
    assert [round(i.x, 7) for i in rig.store.mission] == [47.6, 47.61, 47.62]


def test_missing_item_is_rerequested_on_the_wall_clock_then_the_upload_is_cancelled():
    rig = Rig(max_retries=2, upload_timeout_s=60.0)  # the retry budget runs out first here
    rig.feed(count(2))
    rig.take()
    rig.clock.t += DEFAULT_ITEM_TIMEOUT_S * 0.9
    rig.server.tick()
    assert rig.sent == []  # not yet
    for _ in range(2):
        rig.clock.t += DEFAULT_ITEM_TIMEOUT_S
        rig.server.tick()
        assert rig.last().get_type() == "MISSION_REQUEST_INT" and rig.last().seq == 0
    rig.clock.t += DEFAULT_ITEM_TIMEOUT_S
    rig.server.tick()
    assert rig.last().get_type() == "MISSION_ACK"
    assert rig.last().type == mavlink.MAV_MISSION_OPERATION_CANCELLED
    assert not rig.server.upload_in_progress and rig.server.last_upload_end is UploadEnd.TIMED_OUT
    assert rig.store.version == 0


def test_count_then_silence_is_cancelled_after_the_upload_timeout_and_frees_the_vehicle():
    """Regression (issue 8): a MISSION_COUNT and then nothing held off other uploaders (DENIED) for the whole
    retry budget, 9 s; now the upload is cancelled once the uploader has been silent for upload_timeout_s."""
    rig = Rig(upload_timeout_s=DEFAULT_UPLOAD_TIMEOUT_S)
    start = rig.clock.t
    rig.feed(count(3))
    rig.feed(count(2), link="other", src_system=GCS - 1)
    assert rig.last().get_type() == "MISSION_ACK" and rig.last().type == mavlink.MAV_MISSION_DENIED
    steps = 0
    while rig.server.upload_in_progress and steps < 100:
        rig.clock.t += 0.1
        rig.server.tick()
        steps += 1
    assert rig.server.last_upload_end is UploadEnd.TIMED_OUT
    assert rig.clock.t - start == pytest.approx(DEFAULT_UPLOAD_TIMEOUT_S, abs=0.11)
    assert rig.clock.t - start < DEFAULT_ITEM_TIMEOUT_S * (DEFAULT_MAX_RETRIES + 1)
    assert rig.last().type == mavlink.MAV_MISSION_OPERATION_CANCELLED
    rig.feed(count(2), link="other", src_system=GCS - 1)  # another uploader may start now
    assert rig.last().get_type() == "MISSION_REQUEST_INT" and rig.server.upload_in_progress


def test_an_uploader_that_keeps_sending_is_not_timed_out():
    rig = Rig(upload_timeout_s=1.0, item_timeout_s=0.5)
    rig.feed(count(4))
    for seq in range(4):
        rig.clock.t += 0.9
        rig.server.tick()
        rig.feed(waypoint(seq).to_int_message(1, 1))
    assert rig.last_ack().type == mavlink.MAV_MISSION_ACCEPTED and len(rig.store.mission) == 4


def test_retry_counter_restarts_after_each_received_item():
    rig = Rig(max_retries=1)
    rig.feed(count(3))
    rig.clock.t += DEFAULT_ITEM_TIMEOUT_S
    rig.server.tick()  # retry 1 of item 0
    rig.feed(waypoint(0).to_int_message(1, 1))
    rig.clock.t += DEFAULT_ITEM_TIMEOUT_S
    rig.server.tick()  # item 1 has its own retry budget
    assert rig.last().get_type() == "MISSION_REQUEST_INT" and rig.last().seq == 1


@pytest.mark.parametrize(
    ("item", "result"),
    [
        (waypoint(1, frame=99), mavlink.MAV_MISSION_UNSUPPORTED_FRAME),
        (waypoint(1, lat=91.0), mavlink.MAV_MISSION_INVALID_PARAM5_X),
        (waypoint(1, lon=-181.0), mavlink.MAV_MISSION_INVALID_PARAM6_Y),
        (MissionItem(seq=1, command=12345, frame=mavlink.MAV_FRAME_MISSION), mavlink.MAV_MISSION_UNSUPPORTED),
    ],
    ids=["frame", "lat", "lon", "command"],
)
def test_bad_item_aborts_with_its_error_code_and_keeps_the_old_mission(item, result):
    rig = Rig()
    upload(rig, [waypoint(0), waypoint(1, 47.7)])
    old = rig.store.mission
    rig.feed(count(3))
    rig.feed(waypoint(0).to_int_message(1, 1))
    rig.feed(item.to_int_message(1, 1))
    assert rig.last().get_type() == "MISSION_ACK" and rig.last().type == result
    assert rig.store.mission == old and rig.store.version == 1
    assert not rig.server.upload_in_progress


@pytest.mark.parametrize(
    ("target", "result"),
    [(0.0, mavlink.MAV_MISSION_ERROR), (3.0, mavlink.MAV_MISSION_ERROR),
     (1.5, mavlink.MAV_MISSION_INVALID_PARAM1), (float("nan"), mavlink.MAV_MISSION_INVALID_PARAM1)],
)  # fmt: skip
def test_do_jump_outside_the_mission_is_an_error(target, result):
    """A whole target outside the mission is MAV_MISSION_ERROR (ArduPilot); one that is no item number at all
    (1.5, NaN) is refused naming param1, as its description in ``usvcore.mission`` says."""
    rig = Rig()
    jump = MissionItem(seq=2, command=mavlink.MAV_CMD_DO_JUMP, frame=mavlink.MAV_FRAME_MISSION, param1=target)
    rig.feed(count(3))
    rig.feed(waypoint(0).to_int_message(1, 1))
    rig.feed(waypoint(1).to_int_message(1, 1))
    rig.feed(jump.to_int_message(1, 1))
    assert rig.last().type == result and rig.store.version == 0


def test_do_jump_inside_the_mission_is_accepted():
    rig = Rig()
    jump = MissionItem(seq=2, command=mavlink.MAV_CMD_DO_JUMP, frame=mavlink.MAV_FRAME_MISSION, param1=1, param2=3)
    upload(rig, [waypoint(0), waypoint(1), jump])
    assert rig.last_ack().type == mavlink.MAV_MISSION_ACCEPTED and rig.store.mission[2].param1 == 1


def test_too_many_items_is_no_space():
    rig = Rig()
    rig.store.max_items = 10
    rig.feed(count(11))
    assert rig.last().type == mavlink.MAV_MISSION_NO_SPACE and not rig.server.upload_in_progress


def test_second_uploader_is_denied_while_the_first_continues():
    rig = Rig()
    rig.feed(count(2), link="gcs")
    rig.feed(count(5), link="other", src_system=254)
    link, ack = rig.sent[-1]
    assert link == "other" and ack.type == mavlink.MAV_MISSION_DENIED and ack.target_system == 254
    rig.feed(waypoint(0).to_int_message(1, 1), link="other", src_system=254)
    assert rig.sent[-1][0] == "other" and rig.last().type == mavlink.MAV_MISSION_DENIED
    rig.feed(waypoint(0).to_int_message(1, 1))
    rig.feed(waypoint(1).to_int_message(1, 1))
    assert rig.last_ack().type == mavlink.MAV_MISSION_ACCEPTED and rig.last_ack().target_system == GCS


def test_new_count_from_the_same_peer_restarts_the_upload():
    rig = Rig()
    rig.feed(count(3))
    rig.feed(waypoint(0).to_int_message(1, 1))
    upload(rig, [waypoint(0), waypoint(1)])
    assert rig.last_ack().type == mavlink.MAV_MISSION_ACCEPTED and len(rig.store.mission) == 2


def test_peer_ack_cancels_its_upload_without_touching_the_store():
    rig = Rig()
    rig.feed(count(2))
    rig.feed(mavlink.MAVLink_mission_ack_message(1, 1, mavlink.MAV_MISSION_OPERATION_CANCELLED, MISSION))
    assert not rig.server.upload_in_progress and rig.server.last_upload_end is UploadEnd.CANCELLED_BY_PEER
    rig.take()
    rig.clock.t += 10
    rig.server.tick()
    assert rig.sent == [] and rig.store.version == 0


def test_lost_final_ack_is_repeated_when_the_uploader_resends_its_last_item():
    rig = Rig()
    upload(rig, [waypoint(0), waypoint(1)])
    rig.take()
    rig.clock.t += DEFAULT_ITEM_TIMEOUT_S
    rig.feed(waypoint(1).to_int_message(1, 1))  # the GCS never saw our ACK
    (link, ack), *rest = rig.take()
    assert link == "gcs" and ack.type == mavlink.MAV_MISSION_ACCEPTED and rest == []
    assert rig.store.version == 1  # nothing was stored twice
    rig.feed(waypoint(1).to_int_message(1, 1), link="other", src_system=254)  # not the uploader: ignored
    rig.clock.t += 100
    rig.feed(waypoint(1).to_int_message(1, 1))  # long after: ignored
    assert rig.sent == []


def test_count_zero_clears():
    rig = Rig()
    upload(rig, [waypoint(0), waypoint(1)])
    rig.feed(count(0))
    assert rig.last().get_type() == "MISSION_CURRENT"
    acks = [m for _, m in rig.sent if m.get_type() == "MISSION_ACK"]
    assert acks[-1].type == mavlink.MAV_MISSION_ACCEPTED
    assert rig.store.mission == () and rig.store.version == 2


def test_messages_for_another_system_are_ignored():
    rig = Rig()
    assert not rig.server.handle("gcs", wire(mavlink.MAVLink_mission_count_message(7, 1, 2, MISSION)))
    assert rig.sent == []


def partial(start: int, end: int, mission_type: int = MISSION):
    return mavlink.MAVLink_mission_write_partial_list_message(1, 1, start, end, mission_type)


def test_partial_write_replaces_only_its_slice():
    rig = Rig()
    upload(rig, [waypoint(seq, 40.0 + seq) for seq in range(4)])
    rig.take()
    rig.feed(partial(1, 2))
    for seq in (1, 2):
        assert rig.last().get_type() == "MISSION_REQUEST_INT" and rig.last().seq == seq
        rig.feed(waypoint(seq, 50.0 + seq).to_int_message(1, 1))
    assert rig.last_ack().type == mavlink.MAV_MISSION_ACCEPTED
    assert [round(i.x, 6) for i in rig.store.mission] == [40.0, 51.0, 52.0, 43.0]
    assert rig.store.version == 2 and rig.changes == 2


def test_partial_write_keeps_the_current_item_and_a_full_upload_restarts_it():
    rig = Rig()
    upload(rig, [waypoint(seq, 40.0 + seq) for seq in range(4)])
    rig.server.set_current(3)
    rig.feed(partial(1, 1))
    rig.feed(waypoint(1, 51.0).to_int_message(1, 1))
    assert rig.last_ack().type == mavlink.MAV_MISSION_ACCEPTED and rig.store.current_seq == 3
    upload(rig, [waypoint(seq) for seq in range(4)])
    assert rig.store.current_seq == 0


def test_partial_append_to_a_full_list_is_no_space():
    rig = Rig()
    rig.store.max_items = 3
    upload(rig, [waypoint(seq) for seq in range(3)])
    rig.feed(partial(2, 3))
    assert rig.last().type == mavlink.MAV_MISSION_NO_SPACE and not rig.server.upload_in_progress


def test_partial_write_to_the_end_and_bad_ranges():
    rig = Rig()
    upload(rig, [waypoint(seq, 40.0 + seq) for seq in range(3)])
    rig.feed(partial(2, -1))
    assert rig.last().get_type() == "MISSION_REQUEST_INT" and rig.last().seq == 2
    rig.feed(waypoint(1, 60.0).to_int_message(1, 1))  # outside the slice being written
    assert rig.last_ack().type == mavlink.MAV_MISSION_INVALID_SEQUENCE
    for start, end in [(2, 1), (0, 4), (3, 3), (-2, 1)]:
        rig.feed(partial(start, end))
        assert rig.last().get_type() == "MISSION_ACK" and rig.last().type == mavlink.MAV_MISSION_ERROR, (start, end)
    assert [round(i.x, 6) for i in rig.store.mission] == [40.0, 41.0, 42.0] and not rig.server.upload_in_progress
    rig.feed(partial(2, 3))  # one past the end appends, as ArduPilot
    rig.feed(waypoint(2, 62.0).to_int_message(1, 1))
    rig.feed(waypoint(3, 63.0).to_int_message(1, 1))
    assert rig.last_ack().type == mavlink.MAV_MISSION_ACCEPTED
    assert [round(i.x, 6) for i in rig.store.mission] == [40.0, 41.0, 62.0, 63.0]


# --- download -------------------------------------------------------------------------------------------------
def test_download_returns_home_as_item_0_and_plain_frames_in_any_order():
    rig = Rig()
    upload(rig, [waypoint(0, 1.0, 2.0), waypoint(1, 47.61, -122.21)])
    rig.take()
    rig.feed(mavlink.MAVLink_mission_request_list_message(1, 1, MISSION))
    assert rig.last().get_type() == "MISSION_COUNT" and rig.last().count == 2 and rig.last().target_system == GCS
    for seq in (1, 0, 1):  # any order, repeatedly
        rig.feed(mavlink.MAVLink_mission_request_int_message(1, 1, seq, MISSION))
    one, home, again = (MissionItem.from_message(m) for _, m in rig.take()[-3:])
    assert (home.x, home.y, home.frame) == (HOME.x, HOME.y, mavlink.MAV_FRAME_GLOBAL)
    assert home.current == 1  # the current item is flagged
    assert one == again and one.frame == mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT
    assert one.x == pytest.approx(47.61, abs=1e-7) and one.y == pytest.approx(-122.21, abs=1e-7)


def test_float_request_gets_a_float_item_and_bad_seq_is_invalid_sequence():
    rig = Rig()
    upload(rig, [waypoint(0), waypoint(1)])
    rig.feed(mavlink.MAVLink_mission_request_message(1, 1, 1, MISSION))
    assert rig.last().get_type() == "MISSION_ITEM" and rig.last().frame == mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT
    rig.feed(mavlink.MAVLink_mission_request_int_message(1, 1, 2, MISSION))
    assert rig.last().get_type() == "MISSION_ACK" and rig.last().type == mavlink.MAV_MISSION_INVALID_SEQUENCE


def test_download_during_an_upload_reads_the_old_list_whole():
    rig = Rig()
    upload(rig, [waypoint(0), waypoint(1, 47.61)])
    rig.feed(count(3), link="other", src_system=254)
    rig.feed(waypoint(0, 10.0).to_int_message(1, 1), link="other", src_system=254)
    rig.feed(mavlink.MAVLink_mission_request_list_message(1, 1, MISSION))
    assert rig.last().get_type() == "MISSION_COUNT" and rig.last().count == 2
    rig.feed(mavlink.MAVLink_mission_request_int_message(1, 1, 1, MISSION))
    assert MissionItem.from_message(rig.last()).x == pytest.approx(47.61, abs=1e-7)
    assert rig.server.upload_in_progress


def test_empty_mission_downloads_as_home_only():
    rig = Rig()
    rig.feed(mavlink.MAVLink_mission_request_list_message(1, 1, MISSION))
    assert rig.last().count == 1
    rig.feed(mavlink.MAVLink_fence_point_message(1, 1, 0, 0, 0, 0))  # not ours: ignored without error
    rig.feed(mavlink.MAVLink_mission_request_int_message(1, 1, 0, MISSION))
    assert MissionItem.from_message(rig.last()).x == pytest.approx(HOME.x, abs=1e-7)


# --- fence / rally / other types ------------------------------------------------------------------------------
def test_fence_and_rally_are_stored_with_their_own_commands_only():
    rig = Rig()
    rally = MissionItem(seq=0, command=mavlink.MAV_CMD_NAV_RALLY_POINT, frame=mavlink.MAV_FRAME_GLOBAL_INT, x=47.0)
    upload(rig, [rally], RALLY)
    assert rig.last().type == mavlink.MAV_MISSION_ACCEPTED and rig.last().mission_type == RALLY  # no MISSION_CURRENT
    assert len(rig.store.items(RALLY)) == 1 and rig.store.mission == ()
    upload(rig, [waypoint(0)], FENCE)
    assert rig.last().type == mavlink.MAV_MISSION_UNSUPPORTED and rig.store.items(FENCE) == ()
    rig.feed(mavlink.MAVLink_mission_request_list_message(1, 1, RALLY))
    assert rig.last().count == 1 and rig.last().mission_type == RALLY


def test_unknown_mission_type_is_unsupported():
    rig = Rig()
    rig.feed(count(1, mission_type=7))
    assert rig.last().type == mavlink.MAV_MISSION_UNSUPPORTED and rig.last().mission_type == 7
    rig.feed(mavlink.MAVLink_mission_request_list_message(1, 1, 7))
    assert rig.last().type == mavlink.MAV_MISSION_UNSUPPORTED


# --- clear / current / reached --------------------------------------------------------------------------------
def test_clear_all_types_and_clear_denied_during_anothers_upload():
    rig = Rig()
    upload(rig, [waypoint(0), waypoint(1)])
    rig.feed(count(2), link="other", src_system=254)
    rig.feed(mavlink.MAVLink_mission_clear_all_message(1, 1, mavlink.MAV_MISSION_TYPE_ALL))
    assert rig.sent[-1][0] == "gcs" and rig.last().type == mavlink.MAV_MISSION_DENIED
    rig.feed(mavlink.MAVLink_mission_ack_message(1, 1, mavlink.MAV_MISSION_OPERATION_CANCELLED), "other", 254)
    rig.feed(mavlink.MAVLink_mission_clear_all_message(1, 1, mavlink.MAV_MISSION_TYPE_ALL))
    acks = [m for _, m in rig.sent if m.get_type() == "MISSION_ACK"]
    assert acks[-1].type == mavlink.MAV_MISSION_ACCEPTED and acks[-1].mission_type == mavlink.MAV_MISSION_TYPE_ALL
    assert rig.store.mission == () and rig.changes == 2


def test_set_current_broadcasts_mission_current_and_rejects_bad_seq():
    rig = Rig()
    upload(rig, [waypoint(0), waypoint(1), waypoint(2)])
    rig.take()
    rig.feed(mavlink.MAVLink_mission_set_current_message(1, 1, 2))
    link, current = rig.take()[-1]
    assert link is ALL_LINKS and current.get_type() == "MISSION_CURRENT"
    assert (current.seq, current.total) == (2, 3) and rig.currents == [2]
    rig.feed(mavlink.MAVLink_mission_set_current_message(1, 1, 3))
    (_, text), (link, current) = rig.take()
    assert text.get_type() == "STATUSTEXT" and "out of range" in text.text
    assert link == "gcs" and current.seq == 2 and rig.store.current_seq == 2 and rig.currents == [2]


def test_flight_controller_calls_reach_every_link():
    rig = Rig()
    upload(rig, [waypoint(0), waypoint(1)])
    rig.take()
    rig.server.set_current(1)
    rig.server.item_reached(1)
    (l1, current), (l2, reached) = rig.take()
    assert l1 is ALL_LINKS and current.seq == 1 and l2 is ALL_LINKS and reached.seq == 1
    with pytest.raises(MissionStoreError, match="current seq 5"):
        rig.server.set_current(5)


def test_store_rejects_bad_arguments_by_name():
    store = MissionStore(max_items=1)
    with pytest.raises(MissionStoreError, match="mission_type 9"):
        store.items(9)
    with pytest.raises(MissionStoreError, match="exceed max_items=1"):
        store.replace(MISSION, [waypoint(0), waypoint(1)])
    with pytest.raises(ValueError, match="item_timeout_s"):
        MissionServer(store, clock=FakeClock(), send=print, on_changed=print, home=lambda: HOME, item_timeout_s=0)
