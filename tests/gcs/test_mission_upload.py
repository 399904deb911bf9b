"""The mission-upload state machine (gcs.mission_upload) with a fake clock and a list as sender (MAVSDK
mission-transfer test style): one test per retry / timeout / out-of-order / duplicate / rejection path."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.errors import MissionCancelled, MissionRejected, MissionTransferTimeout
from gcs.mission_protocol import (
    KEEPS_PREVIOUS,
    UNKNOWN_AFTER_ALL_SENT,
    TransferStatus,
)
from gcs.mission_upload import UploadTransfer
from tests.gcs.mission_wire import (
    WP,
    ack,
    request_float,
    request_int,
    run_until_done,
    types,
    upload,
)
from usvcore.mission import MissionItem


# --- upload -------------------------------------------------------------------------------------------------
def test_upload_happy_path_answers_each_request_with_mission_item_int():
    t = upload(3)
    out = t.start(0.0)
    assert types(out) == ["MISSION_COUNT"] and out[0].count == 3 and out[0].target_system == 1
    for seq in range(3):
        sent = t.on_message(request_int(seq), 0.1 * seq)
        assert types(sent) == ["MISSION_ITEM_INT"] and sent[0].seq == seq
        assert sent[0].x == round((45.1234567 + seq * 1e-4) * 1e7)
    assert t.on_message(ack(mavlink.MAV_MISSION_ACCEPTED), 0.5) == []
    assert t.status is TransferStatus.DONE and t.error is None and t.resends == 0


def test_upload_answers_deprecated_mission_request_with_mission_item():
    t = upload(2)
    t.start(0.0)
    sent = t.on_message(request_float(0), 0.1)
    assert types(sent) == ["MISSION_ITEM"] and math.isclose(sent[0].x, 45.1234567, abs_tol=1e-5)
    assert types(t.on_message(request_int(1), 0.2)) == ["MISSION_ITEM_INT"]


def test_upload_answers_out_of_order_and_repeated_requests():
    t = upload(4)
    t.start(0.0)
    order = [0, 2, 1, 2, 3, 3]
    answered = [t.on_message(request_int(seq), 0.1 * k)[0].seq for k, seq in enumerate(order)]
    assert answered == order
    assert t.repeated_requests == 2 and t.requests == 6
    t.on_message(ack(mavlink.MAV_MISSION_ACCEPTED), 0.2)
    assert t.status is TransferStatus.DONE


def test_upload_does_not_answer_a_repeat_that_a_duplicated_message_caused():
    """A link that duplicates our item makes the vehicle request the next one twice at once; answering both would
    snowball (each extra answer is a duplicate item that draws one more request)."""
    t = upload(3)
    t.start(0.0)
    t.on_message(request_int(0), 0.1)
    assert types(t.on_message(request_int(1), 0.2)) == ["MISSION_ITEM_INT"]
    assert t.on_message(request_int(1), 0.201) == []  # the copy's request, 1 ms later
    assert t.ignored_repeats == 1
    assert types(t.on_message(request_int(1), 0.3)) == ["MISSION_ITEM_INT"]  # a real re-request is answered


def test_a_stale_request_the_link_delayed_does_not_send_the_resends_back_to_its_item():
    """A request for item 1 that a radio delivered after the one for item 3: the vehicle holds items 0-2, so the
    resend timer keeps sending item 3 (and the next), never item 1 (which it would refuse as out of sequence)."""
    t = upload(5)
    t.start(0.0)
    for k, seq in enumerate(range(4)):
        t.on_message(request_int(seq), 0.1 * (k + 1))
    assert [m.seq for m in t.on_message(request_int(1), 0.5)] == [1]  # answered, as any repeat
    assert t.repeated_requests == 1 and t.last_seq == 3
    sends, _ = run_until_done(t, 0.5, limit_s=1.0)
    resent = {m.seq for m in sends if m.get_type() == "MISSION_ITEM_INT"}
    assert resent == {3, 4}, resent


def test_upload_resends_count_then_fails_within_the_spec_bound_keeping_previous_mission():
    t = upload(3)
    sends = t.start(0.0)
    more, ended = run_until_done(t, 0.0)
    sends += more
    # no round trip measured yet: resends max_resend_s apart; gives up after 1.5 s x (5 + 1)
    assert types(sends) == ["MISSION_COUNT"] * 18 + ["MISSION_ACK"]  # and a best-effort OPERATION_CANCELLED
    assert sends[-1].type == mavlink.MAV_MISSION_OPERATION_CANCELLED
    assert t.status is TransferStatus.FAILED and isinstance(t.error, MissionTransferTimeout)
    assert ended == pytest.approx(9.0)
    assert str(t.error) == (
        "no MISSION_REQUEST for MISSION_COUNT 3 after 18 sends in 9.0 s; the vehicle keeps its previous mission"
    )
    assert t.error.vehicle_state == KEEPS_PREVIOUS and t.error.item_seq is None


def test_resend_interval_adapts_to_the_measured_round_trip_and_backs_off():
    t = upload(3)
    t.start(0.0)
    t.on_message(request_int(0), 0.001)  # 1 ms round trip
    t.on_message(request_int(1), 0.002)
    assert t.srtt_s == pytest.approx(0.001)
    sends = []
    times = []
    now = 0.002
    while len(sends) < 5:
        now = round(now + 0.001, 6)
        out = t.on_tick(now)
        if out:
            sends.append([m.seq for m in out])
            times.append(now)
    assert sends == [[1, 2]] * 5  # the last item asked for, and the next (its request may be what was lost)
    gaps = [b - a for a, b in zip([0.002, *times], times, strict=False)]
    assert gaps == pytest.approx(
        [0.01, 0.015, 0.0225, 0.03375, 0.050625], abs=0.0015
    )  # min_resend_s, x1.5 on each loss (max_resend_s caps it later)


def test_upload_count_resend_followed_by_request_recovers():
    t = upload(1)
    t.start(0.0)
    assert t.on_tick(0.4) == []
    assert types(t.on_tick(0.5)) == ["MISSION_COUNT"]
    assert types(t.on_message(request_int(0), 0.6)) == ["MISSION_ITEM_INT"]
    t.on_message(ack(mavlink.MAV_MISSION_ACCEPTED), 0.7)
    assert t.status is TransferStatus.DONE and t.resends == 1


def test_upload_resends_last_item_when_vehicle_goes_quiet_then_fails_naming_it():
    t = upload(4)
    t.start(0.0)
    t.on_message(request_int(0), 0.1)
    t.on_message(request_int(1), 0.2)  # measured round trip 0.1 s: resend after srtt + 4 rttvar = 0.25 s
    assert t.on_tick(0.44) == []
    resent = t.on_tick(0.45)
    assert types(resent) == ["MISSION_ITEM_INT"] * 2 and [m.seq for m in resent] == [1, 2]  # and the next, ahead
    sends, ended = run_until_done(t, 0.45)
    # silent for half the give-up time: one MISSION_COUNT to restart the upload, then the full bound again
    assert types(sends).count("MISSION_COUNT") == 1 and t.restarts == 1
    assert 0.2 + 4.5 + 9.0 <= ended <= 0.2 + 5.0 + 9.0
    assert isinstance(t.error, MissionTransferTimeout) and t.error.item_seq == 1
    assert "vehicle stopped requesting items after item 1 (0 of 4 sent since MISSION_COUNT was sent again; " in str(
        t.error
    )  # the restarted exchange counts afresh
    assert t.error.vehicle_state == KEEPS_PREVIOUS  # item 3 never went out


def test_a_resend_sends_the_next_item_too_and_recovers_a_lost_request_in_one_round_trip():
    """The vehicle got item 1 but its request for item 2 was lost: the resend's item 1 draws INVALID_SEQUENCE (as
    ArduPilot answers an item it does not wait for: the upload goes on), item 2 is taken, and the request for 3
    comes back one round trip later, timed against item 2 (sent once)."""
    t = upload(4)
    t.start(0.0)
    t.on_message(request_int(0), 0.3)
    t.on_message(request_int(1), 0.6)
    resent = t.on_tick(2.0)
    assert [m.seq for m in resent] == [1, 2] and t.sent_ahead == 1
    assert t.on_message(ack(mavlink.MAV_MISSION_INVALID_SEQUENCE), 2.3) == []
    assert t.running and t.invalid_sequence_acks == 1
    before = t.srtt_s
    assert [m.seq for m in t.on_message(request_int(3), 2.0 + 0.3)] == [3]
    assert t.srtt_s == pytest.approx(0.875 * before + 0.125 * 0.3)  # item 2 went out once: a sample
    assert t.progress == (4, 4)
    t.on_message(ack(mavlink.MAV_MISSION_ACCEPTED), 2.9)
    assert t.status is TransferStatus.DONE


def test_a_request_for_an_item_sent_ahead_moments_ago_is_not_answered_again():
    """Our item 1 was lost: the resend brings items 1 and 2, the vehicle takes both and asks for 2 (on taking 1)
    and 3 (on taking 2). Item 2 is on its way when its request comes: sending it again would only draw an
    INVALID_SEQUENCE."""
    t = upload(4)
    t.start(0.0)
    t.on_message(request_int(0), 0.3)
    t.on_message(request_int(1), 0.6)
    assert [m.seq for m in t.on_tick(2.0)] == [1, 2]
    assert t.on_message(request_int(2), 2.3) == []
    assert [m.seq for m in t.on_message(request_int(3), 2.31)] == [3]
    assert t.on_message(ack(mavlink.MAV_MISSION_ACCEPTED), 2.6) == [] and t.status is TransferStatus.DONE


def test_the_last_item_sent_ahead_and_taken_ends_the_upload_on_its_ack():
    t = upload(2)
    t.start(0.0)
    t.on_message(request_int(0), 0.3)
    assert [m.seq for m in t.on_tick(2.0)] == [0, 1]  # the request for item 1 was lost
    t.on_message(ack(mavlink.MAV_MISSION_ACCEPTED), 2.3)  # the vehicle took item 1 unasked and is done
    assert t.status is TransferStatus.DONE and t.error is None


def test_the_first_resend_fits_the_link_round_trip_measured_before():
    """On a 0.9 s radio path (TIMESYNC) the first MISSION_COUNT resend waits for the round trip (2 x 0.9 s, the
    slowest interval that link allows), not the 0.5 s that would flood it; the give-up time grows with it."""
    t = UploadTransfer([], target_system=1, link_rtt_s=0.9)
    assert t.start(0.0)[0].get_type() == "MISSION_COUNT"
    assert t.deadline == pytest.approx(1.8)
    assert t._give_up_at == pytest.approx(6 * 1.8)  # the spec's 6 sends at that interval: more than 9 s
    with pytest.raises(ValueError, match="link_rtt_s must be a positive number of seconds or None, got -1"):
        UploadTransfer([], target_system=1, link_rtt_s=-1)


def test_upload_restarted_after_a_stall_completes():
    t = upload(3)
    t.start(0.0)
    t.on_message(request_int(0), 0.1)
    t.on_message(request_int(1), 0.2)
    sends = []
    now = 0.2
    while "MISSION_COUNT" not in types(sends):
        now = round(now + 0.01, 6)
        sends += t.on_tick(now)
    for seq in range(3):  # the vehicle starts over; repeats are answered
        assert t.on_message(request_int(seq), now + 0.1 * (seq + 1))[0].seq == seq
    t.on_message(ack(mavlink.MAV_MISSION_ACCEPTED), now + 0.5)
    assert t.status is TransferStatus.DONE


def test_upload_without_final_ack_says_outcome_unknown():
    t = upload(2)
    t.start(0.0)
    t.on_message(request_int(0), 0.1)
    t.on_message(request_int(1), 0.2)
    _, ended = run_until_done(t, 0.2)
    assert ended == pytest.approx(0.2 + 3.0)  # ack_s after the last item went out
    assert t.ack_missing_only and t.error.vehicle_state == UNKNOWN_AFTER_ALL_SENT
    assert "no MISSION_ACK after all 2 items were sent" in str(t.error)


def test_upload_error_ack_names_last_requested_item_and_result():
    t = upload(3)
    t.start(0.0)
    t.on_message(request_int(0), 0.1)
    t.on_message(request_int(1), 0.2)
    t.on_message(ack(mavlink.MAV_MISSION_INVALID_PARAM5_X), 0.3)
    assert t.status is TransferStatus.FAILED and isinstance(t.error, MissionRejected)
    assert t.error.item_seq == 1 and t.error.result == "MAV_MISSION_INVALID_PARAM5_X"
    assert str(t.error) == (
        "vehicle rejected item 1 (NAV_WAYPOINT): MAV_MISSION_INVALID_PARAM5_X; the vehicle keeps its previous mission"
    )


def test_upload_refused_count_is_a_rejection_without_item():
    t = upload(3)
    t.start(0.0)
    t.on_message(ack(mavlink.MAV_MISSION_NO_SPACE), 0.1)
    assert isinstance(t.error, MissionRejected) and t.error.item_seq is None
    assert str(t.error).startswith("vehicle refused MISSION_COUNT 3: MAV_MISSION_NO_SPACE")


def test_upload_ignores_stale_accept_and_stray_messages():
    t = upload(2)
    t.start(0.0)
    assert t.on_message(ack(mavlink.MAV_MISSION_ACCEPTED), 0.1) == []  # an old ACK: not all items sent yet
    assert t.on_message(request_int(5), 0.1) == []  # seq out of range
    assert t.on_message(request_int(0, mission_type=mavlink.MAV_MISSION_TYPE_FENCE), 0.1) == []  # other type
    assert t.running and t.requests == 0


def test_upload_fails_when_vehicle_keeps_re_requesting_the_same_item():
    t = upload(2)
    t.start(0.0)
    now = 0.0
    while t.running and now < 20:
        now = round(now + 0.5, 6)
        assert types(t.on_message(request_int(0), now)) == ["MISSION_ITEM_INT"]  # every repeat is answered...
        t.on_tick(now)
    # ...but repeats are not progress: our answers never reach the vehicle, so the spec bound applies
    assert now == pytest.approx(0.5 + 9.0)
    assert isinstance(t.error, MissionTransferTimeout) and t.error.item_seq == 0
    assert "after item 0 (1 of 2 sent;" in str(t.error)


def test_upload_cancel_sends_operation_cancelled():
    t = upload(3)
    t.start(0.0)
    t.on_message(request_int(0), 0.1)
    out = t.cancel(0.2)
    assert types(out) == ["MISSION_ACK"] and out[0].type == mavlink.MAV_MISSION_OPERATION_CANCELLED
    assert t.status is TransferStatus.CANCELLED and isinstance(t.error, MissionCancelled)
    assert t.error.vehicle_state == KEEPS_PREVIOUS
    assert t.on_message(request_int(1), 0.3) == [] and t.cancel(0.4) == []


def test_upload_copies_renumbered_items_and_leaves_callers_untouched():
    items = [MissionItem(seq=7, command=WP, x=1.0, y=2.0), MissionItem(seq=7, command=WP, x=3.0, y=4.0)]
    before = list(items)
    t = UploadTransfer(items, target_system=1, mission_type=mavlink.MAV_MISSION_TYPE_RALLY)
    t.start(0.0)
    sent = t.on_message(request_int(1, mission_type=mavlink.MAV_MISSION_TYPE_RALLY), 0.1)
    assert sent[0].seq == 1 and sent[0].mission_type == mavlink.MAV_MISSION_TYPE_RALLY
    assert items == before and items[1].seq == 7


def test_upload_of_empty_mission_finishes_on_ack():
    t = upload(0)
    assert t.start(0.0)[0].count == 0
    t.on_message(ack(mavlink.MAV_MISSION_ACCEPTED), 0.1)
    assert t.status is TransferStatus.DONE


def test_send_ahead_sends_the_next_items_unasked_and_does_not_answer_their_requests_again():
    """To a vehicle that takes in-order items unasked (ArduPilot), each request brings up to send_ahead more; the
    requests for items already on their way are not answered twice."""
    t = UploadTransfer([MissionItem(seq=0, command=WP, x=float(k), y=1.0) for k in range(6)], target_system=1,
                       send_ahead=2)  # fmt: skip
    t.start(0.0)
    assert [m.seq for m in t.on_message(request_int(0), 0.3)] == [0, 1, 2]
    assert [m.seq for m in t.on_message(request_int(1), 0.6)] == [3]
    assert [m.seq for m in t.on_message(request_int(2), 0.6)] == [4]
    assert [m.seq for m in t.on_message(request_int(3), 0.9)] == [5]
    assert t.on_message(request_int(4), 0.9) == [] and t.on_message(request_int(5), 0.9) == []
    t.on_message(ack(mavlink.MAV_MISSION_ACCEPTED), 1.0)
    assert t.status is TransferStatus.DONE and t.sent_ahead == 5 and t.resends == 0


@pytest.mark.parametrize("bad", [-1, 9, 1.0, True])
def test_send_ahead_must_be_a_small_integer(bad):
    with pytest.raises(ValueError, match="send_ahead must be an integer in 0..8, got "):
        UploadTransfer([], target_system=1, send_ahead=bad)
