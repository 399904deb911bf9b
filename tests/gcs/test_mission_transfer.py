"""The mission-transfer state machines with a fake clock and a list as sender (MAVSDK mission-transfer test style),
one test per retry / timeout / out-of-order / duplicate / rejection path, then MissionClient over an in-process
loopback to the simulator's own vehicle-side MissionServer (sim.mission_server, an independent implementation)."""

from __future__ import annotations

import math
import threading
import time
from dataclasses import replace

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.errors import MissionCancelled, MissionError, MissionRejected, MissionTransferTimeout, MissionVerifyFailed
from gcs.mission_compare import compare_missions
from gcs.mission_download import DownloadTransfer
from gcs.mission_protocol import (
    KEEPS_PREVIOUS,
    UNCHANGED,
    UNKNOWN_AFTER_ALL_SENT,
    ClearTransfer,
    MissionTimeouts,
    SetCurrentTransfer,
    TransferStatus,
)
from gcs.mission_transfer import MissionClient
from gcs.mission_upload import UploadTransfer
from sim.mission_server import MissionServer, MissionStore
from usvcore.mission import MissionItem

VEHICLE = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
TIMEOUTS = MissionTimeouts()  # spec: 1.5 s x (5 + 1) without progress; resends 0.05..0.5 s apart
WP = mavlink.MAV_CMD_NAV_WAYPOINT


def from_vehicle(msg):
    """Give a constructed message the header of one received from system 1, component 1."""
    msg.pack(VEHICLE)
    return msg


def request_int(seq, mission_type=0):
    return from_vehicle(mavlink.MAVLink_mission_request_int_message(255, 190, seq, mission_type))


def request_float(seq):
    return from_vehicle(mavlink.MAVLink_mission_request_message(255, 190, seq, 0))


def ack(result, mission_type=0):
    return from_vehicle(mavlink.MAVLink_mission_ack_message(255, 190, result, mission_type))


def count(n, mission_type=0):
    return from_vehicle(mavlink.MAVLink_mission_count_message(255, 190, n, mission_type))


def item_msg(item: MissionItem, *, as_int=True):
    msg = item.to_int_message(255, 190) if as_int else item.to_float_message(255, 190)
    return from_vehicle(msg)


def mission(n: int) -> list[MissionItem]:
    return [
        MissionItem(seq=i, command=WP, frame=mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, x=45.1234567 + i * 1e-4,
                    y=-122.7654321 - i * 1e-4, z=0.0)
        for i in range(n)
    ]  # fmt: skip


def types(messages) -> list[str]:
    return [m.get_type() for m in messages]


def upload(n=3, **kw) -> UploadTransfer:
    return UploadTransfer(mission(n), target_system=1, target_component=1, timeouts=TIMEOUTS, **kw)


# --- timeouts value object ----------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"item_s": 0}, "MissionTimeouts.item_s must be a positive number of seconds, got 0"),
        ({"ack_s": float("nan")}, "MissionTimeouts.ack_s must be a positive number of seconds, got nan"),
        ({"retries": -1}, "MissionTimeouts.retries must be an integer >= 0, got -1"),
        ({"retries": 2.5}, "MissionTimeouts.retries must be an integer >= 0, got 2.5"),
        ({"min_resend_s": 1.0}, "MissionTimeouts.min_resend_s 1.0 must not exceed max_resend_s 0.5"),
    ],
)
def test_timeouts_reject_bad_values_by_name(kwargs, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)")):
        MissionTimeouts(**kwargs)


def test_unknown_mission_type_is_refused():
    with pytest.raises(ValueError, match="mission_type must be"):
        UploadTransfer(mission(1), target_system=1, mission_type=7)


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


def run_until_done(t, now: float, step: float = 0.01, limit_s: float = 60.0) -> tuple[list, float]:
    """Tick a transfer with nothing arriving until it ends; the messages it sent and the time it ended."""
    sends = []
    end = now + limit_s
    while t.running and now < end:
        now = round(now + step, 6)
        sends += t.on_tick(now)
    return sends, now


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
            sends += out
            times.append(now)
    assert [m.seq for m in sends] == [1] * 5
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
    t = upload(3)
    t.start(0.0)
    t.on_message(request_int(0), 0.1)
    t.on_message(request_int(1), 0.2)  # measured round trip 0.1 s: resend after srtt + 4 rttvar = 0.25 s
    assert t.on_tick(0.44) == []
    resent = t.on_tick(0.45)
    assert types(resent) == ["MISSION_ITEM_INT"] and resent[0].seq == 1
    sends, ended = run_until_done(t, 0.45)
    # silent for half the give-up time: one MISSION_COUNT to restart the upload, then the full bound again
    assert types(sends).count("MISSION_COUNT") == 1 and t.restarts == 1
    assert 0.2 + 4.5 + 9.0 <= ended <= 0.2 + 5.0 + 9.0
    assert isinstance(t.error, MissionTransferTimeout) and t.error.item_seq == 1
    assert "vehicle stopped requesting items after item 1 (2 of 3 sent; " in str(t.error)
    assert t.error.vehicle_state == KEEPS_PREVIOUS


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


# --- download -----------------------------------------------------------------------------------------------
def download() -> DownloadTransfer:
    return DownloadTransfer(target_system=1, target_component=1, timeouts=TIMEOUTS)


def test_download_happy_path_requests_each_item_and_acks():
    items = mission(3)
    t = download()
    assert types(t.start(0.0)) == ["MISSION_REQUEST_LIST"]
    out = t.on_message(count(3), 0.1)
    for seq in range(3):
        assert types(out) == ["MISSION_REQUEST_INT"] and out[0].seq == seq
        out = t.on_message(item_msg(items[seq]), 0.2)
    assert types(out) == ["MISSION_ACK"] and out[0].type == mavlink.MAV_MISSION_ACCEPTED
    assert t.status is TransferStatus.DONE and t.result.int_form
    assert [round(i.x, 7) for i in t.result.items] == [round(i.x, 7) for i in items]


def test_download_resends_request_list_then_fails_cleanly():
    t = download()
    sends = t.start(0.0)
    more, ended = run_until_done(t, 0.0)
    sends += more
    assert types(sends) == ["MISSION_REQUEST_LIST"] * 18 and ended == pytest.approx(9.0)
    assert str(t.error) == (
        "no MISSION_COUNT after 18 sends in 9.0 s of MISSION_REQUEST_LIST; the vehicle's mission is unchanged"
    )
    assert t.error.vehicle_state == UNCHANGED


def test_download_re_requests_a_missing_item_on_timeout():
    items = mission(2)
    t = download()
    t.start(0.0)
    t.on_message(count(2), 0.1)
    t.on_message(item_msg(items[0]), 0.2)
    assert t.on_tick(0.44) == []
    again = t.on_tick(0.45)
    assert types(again) == ["MISSION_REQUEST_INT"] and again[0].seq == 1
    t.on_message(item_msg(items[1]), 0.5)
    assert t.status is TransferStatus.DONE and t.resends == 1


def test_download_accepts_out_of_order_and_duplicate_items():
    items = mission(3)
    t = download()
    t.start(0.0)
    t.on_message(count(3), 0.1)
    assert t.on_message(item_msg(items[2]), 0.2) == []  # unsolicited, stored; still waiting for 0
    assert t.on_message(item_msg(items[2]), 0.2) == []  # duplicate
    assert t.on_message(item_msg(items[0]), 0.3)[0].seq == 1  # 2 is already here
    assert types(t.on_message(item_msg(items[1]), 0.4)) == ["MISSION_ACK"]
    assert t.duplicates == 1 and [i.seq for i in t.result.items] == [0, 1, 2]


def test_download_window_keeps_several_requests_in_flight_and_re_requests_only_the_missing():
    items = mission(6)
    t = DownloadTransfer(target_system=1, timeouts=TIMEOUTS, window=3)
    t.start(0.0)
    assert [m.seq for m in t.on_message(count(6), 0.1)] == [0, 1, 2]
    assert [m.seq for m in t.on_message(item_msg(items[1]), 0.11)] == [3]  # item 0 (or its request) was lost
    assert [m.seq for m in t.on_message(item_msg(items[2]), 0.12)] == [4]
    again = t.on_tick(0.5)
    assert [m.seq for m in again] == [0, 3, 4] and types(again) == ["MISSION_REQUEST_INT"] * 3
    assert [m.seq for m in t.on_message(item_msg(items[4]), 0.6)] == [5]  # a slot is free again
    assert t.on_message(item_msg(items[0]), 0.6) == [] and t.on_message(item_msg(items[3]), 0.6) == []
    assert types(t.on_message(item_msg(items[5]), 0.61)) == ["MISSION_ACK"] and t.status is TransferStatus.DONE
    assert [i.seq for i in t.result.items] == list(range(6))


@pytest.mark.parametrize("window", [0, 65, 2.0, True])
def test_download_window_must_be_1_to_64(window):
    with pytest.raises(ValueError, match="window must be an integer in 1..64, got "):
        DownloadTransfer(target_system=1, window=window)


def test_download_ignores_duplicate_count():
    t = download()
    t.start(0.0)
    t.on_message(count(2), 0.1)
    assert t.on_message(count(9), 0.2) == [] and t.count == 2


def test_download_switches_to_mission_request_when_vehicle_answers_with_mission_item():
    items = mission(2)
    t = download()
    t.start(0.0)
    t.on_message(count(2), 0.1)
    out = t.on_message(item_msg(items[0], as_int=False), 0.2)
    assert types(out) == ["MISSION_REQUEST"]
    t.on_message(item_msg(items[1], as_int=False), 0.3)
    assert t.status is TransferStatus.DONE and not t.result.int_form


def test_download_falls_back_to_mission_request_when_int_form_is_unanswered():
    t = download()
    t.start(0.0)
    t.on_message(count(1), 0.1)
    sent, _ = run_until_done(t, 0.1, limit_s=2.0)
    assert types(sent)[:3] == ["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_REQUEST"]


def test_download_of_empty_list_acks_at_once():
    t = download()
    t.start(0.0)
    assert types(t.on_message(count(0), 0.1)) == ["MISSION_ACK"] and t.result.items == ()


def test_download_error_ack_is_a_rejection():
    t = download()
    t.start(0.0)
    t.on_message(ack(mavlink.MAV_MISSION_UNSUPPORTED), 0.1)
    assert isinstance(t.error, MissionRejected) and t.error.result == "MAV_MISSION_UNSUPPORTED"


def test_download_ignores_invalid_sequence_ack_meant_for_an_earlier_longer_download():
    items = mission(2)
    t = download()
    t.start(0.0)
    t.on_message(count(2), 0.1)
    assert t.on_message(ack(mavlink.MAV_MISSION_INVALID_SEQUENCE), 0.15) == [] and t.running and t.stale_acks == 1
    t.on_message(item_msg(items[0]), 0.2)
    t.on_message(item_msg(items[1]), 0.3)
    assert t.status is TransferStatus.DONE


def test_download_item_timeout_names_the_item():
    items = mission(3)
    t = download()
    t.start(0.0)
    t.on_message(count(3), 0.1)
    t.on_message(item_msg(items[0]), 0.2)
    run_until_done(t, 0.2)
    assert t.error.item_seq == 1 and "item 1 never arrived after " in str(t.error)
    assert str(t.error).endswith("s of its request (1 of 3 received); the vehicle's mission is unchanged")


# --- clear and set current ----------------------------------------------------------------------------------
def test_clear_until_ack():
    t = ClearTransfer(target_system=1, timeouts=TIMEOUTS)
    assert types(t.start(0.0)) == ["MISSION_CLEAR_ALL"]
    assert types(t.on_tick(0.5)) == ["MISSION_CLEAR_ALL"]
    t.on_message(ack(mavlink.MAV_MISSION_ACCEPTED), 0.6)
    assert t.status is TransferStatus.DONE


def test_clear_timeout_and_rejection():
    t = ClearTransfer(target_system=1, timeouts=MissionTimeouts(item_s=1.0, retries=1))
    t.start(0.0)
    sends, ended = run_until_done(t, 0.0)
    assert len(sends) == 3 and ended == pytest.approx(2.0)
    assert isinstance(t.error, MissionTransferTimeout) and "may or may not be cleared" in str(t.error)
    r = ClearTransfer(target_system=1)
    r.start(0.0)
    r.on_message(ack(mavlink.MAV_MISSION_DENIED), 0.1)
    assert isinstance(r.error, MissionRejected) and "MAV_MISSION_DENIED" in str(r.error)


def test_set_current_confirmed_by_mission_current():
    t = SetCurrentTransfer(3, target_system=1, timeouts=TIMEOUTS)
    assert t.start(0.0)[0].seq == 3
    t.on_message(from_vehicle(mavlink.MAVLink_mission_current_message(2, 5)), 0.1)
    assert t.running
    t.on_message(from_vehicle(mavlink.MAVLink_mission_current_message(3, 5)), 0.2)
    assert t.status is TransferStatus.DONE
    with pytest.raises(ValueError, match="seq must be an integer in 0..65535, got -1"):
        SetCurrentTransfer(-1, target_system=1)


def test_set_current_beyond_the_vehicles_mission_is_refused():
    t = SetCurrentTransfer(9, target_system=1, timeouts=TIMEOUTS)
    t.start(0.0)
    t.on_message(from_vehicle(mavlink.MAVLink_mission_current_message(2, 5)), 0.1)
    assert isinstance(t.error, MissionRejected) and t.error.item_seq == 9
    assert str(t.error) == "item 9 is not in the vehicle's mission of 5 items; the vehicle's current item is unchanged"


def test_client_clear_is_verified_by_reading_back():
    link = LoopbackLink()
    client = MissionClient(link, 1, timeouts=FAST)
    client.upload(mission(4))
    client.clear()
    assert [i.seq for i in client.download()] == [0]  # only the vehicle's home
    client.upload(mission(4))

    def lose_clear_but_deliver_a_late_ack(msg) -> bool:
        if msg.get_type() != "MISSION_CLEAR_ALL":
            return False
        link._to_gcs(mavlink.MAVLink_mission_ack_message(255, 190, mavlink.MAV_MISSION_ACCEPTED, 0))  # an old copy
        return True

    link.drop = lose_clear_but_deliver_a_late_ack
    with pytest.raises(MissionVerifyFailed, match="the vehicle still holds 4 items after MISSION_CLEAR_ALL"):
        client.clear()


# --- verification -------------------------------------------------------------------------------------------
def test_compare_allows_wire_quantisation_plain_frames_and_replaced_home():
    sent = mission(3)
    home = MissionItem(seq=0, command=WP, frame=mavlink.MAV_FRAME_GLOBAL, x=10.0, y=20.0)
    plain = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT
    back = [home] + [replace(MissionItem.from_message(item_msg(i)), frame=plain) for i in sent[1:]]
    assert compare_missions(sent, back) == []
    moved = [*back[:2], replace(back[2], x=back[2].x + 3e-7)]
    (diff,) = compare_missions(sent, moved)
    assert diff.seq == 2 and diff.field == "x"
    assert compare_missions(sent, back[:2])[0].field == "count"


def test_compare_float_form_and_nan_params():
    sent = [MissionItem(seq=0, command=WP), MissionItem(seq=1, command=WP, param1=float("nan"), x=45.1234567, y=9.5)]
    back = [sent[0], MissionItem.from_message(item_msg(sent[1], as_int=False))]
    assert compare_missions(sent, back, int_form=False) == []


# --- MissionClient over an in-process loopback to the simulator's MissionServer --------------------------------
class LoopbackLink:
    """A Connection-shaped link whose far end is sim.mission_server.MissionServer in this process.

    Messages go through the real MAVLink codec (pack, parse) both ways; ``drop`` lets a test lose a message.
    """

    def __init__(self) -> None:
        self.source_system = 255
        self._gcs = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
        self._gcs.robust_parsing = True
        self._veh = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        self._subs: list = []
        self.sent: list = []
        self.drop = lambda msg: False
        self.home = MissionItem(seq=0, command=WP, frame=mavlink.MAV_FRAME_GLOBAL, x=45.0, y=-122.0)
        self.store = MissionStore()
        self.server = MissionServer(self.store, clock=time.monotonic, send=lambda _link, m: self._to_gcs(m),
                                    on_changed=lambda: None, home=lambda: self.home)  # fmt: skip

    def send(self, msg) -> None:
        self.sent.append(msg)
        if self.drop(msg):
            return
        (parsed,) = self._veh.parse_buffer(msg.pack(self._gcs))
        self.server.handle("gcs", parsed)

    def _to_gcs(self, msg) -> None:
        for parsed in self._gcs.parse_buffer(msg.pack(self._veh)) or []:
            for callback, kinds in list(self._subs):
                if kinds is None or parsed.get_type() in kinds:
                    callback(parsed)

    def subscribe(self, callback, types=None):
        entry = (callback, types)
        self._subs.append(entry)
        return lambda: self._subs.remove(entry)


FAST = MissionTimeouts(item_s=0.1, ack_s=0.2, retries=2, max_resend_s=0.05)


def test_client_upload_verifies_and_leaves_the_users_list_untouched():
    link = LoopbackLink()
    items = mission(20)
    snapshot = list(items)
    seen = []
    report = MissionClient(link, 1, timeouts=FAST).upload(
        items, progress=lambda done, total: seen.append((done, total))
    )
    assert report.verified and report.ack_received and report.int_form and report.items == 20
    assert items == snapshot
    assert seen[-1] == (20, 20)
    stored = link.store.items()
    assert len(stored) == 20 and abs(stored[5].x - items[5].x) < 1e-7
    downloaded = MissionClient(link, 1, timeouts=FAST).download()
    assert downloaded[0].x == 45.0  # home replaced by the vehicle's
    assert downloaded[5].frame == mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT  # *_INT returned plain


def test_client_rally_points_round_trip_without_home_substitution():
    link = LoopbackLink()
    client = MissionClient(link, 1, timeouts=FAST)
    rally = [
        MissionItem(seq=i, command=mavlink.MAV_CMD_NAV_RALLY_POINT, x=45.01 + i * 1e-3, y=-122.01, z=10.0)
        for i in range(3)
    ]
    report = client.upload(rally, mavlink.MAV_MISSION_TYPE_RALLY)
    assert report.verified
    held = client.download(mavlink.MAV_MISSION_TYPE_RALLY)
    assert [round(i.x, 7) for i in held] == [45.01, 45.011, 45.012]  # item 0 is a rally point, not home
    assert all(i.mission_type == mavlink.MAV_MISSION_TYPE_RALLY for i in held)
    assert len(client.download()) == 1  # the MISSION list is untouched (home only)


def test_client_refuses_bad_item_before_sending_anything():
    link = LoopbackLink()
    bad = [*mission(2), MissionItem(seq=2, command=WP, frame=mavlink.MAV_FRAME_GLOBAL, x=91.0, y=0.0)]
    with pytest.raises(
        MissionRejected, match="item 2 \\(NAV_WAYPOINT\\) would be rejected: MAV_MISSION_INVALID_PARAM5_X"
    ):
        MissionClient(link, 1, timeouts=FAST).upload(bad)
    assert link.sent == []


def test_client_refuses_nan_coordinates_before_sending_anything():
    link = LoopbackLink()
    bad = [*mission(1), MissionItem(seq=1, command=mavlink.MAV_CMD_DO_CHANGE_SPEED, x=float("nan"))]
    with pytest.raises(MissionRejected, match=r"item 1 \(DO_CHANGE_SPEED\): x/y must be finite numbers, got nan"):
        MissionClient(link, 1, timeouts=FAST).upload(bad, check_items=False)
    assert link.sent == []


def test_client_cancels_the_vehicle_side_when_a_progress_callback_raises():
    link = LoopbackLink()

    def broken(done: int, total: int) -> None:
        if done == 2:
            raise RuntimeError("progress bar crashed")

    with pytest.raises(RuntimeError, match="progress bar crashed"):
        MissionClient(link, 1, timeouts=FAST).upload(mission(5), progress=broken)
    assert link.sent[-1].get_type() == "MISSION_ACK" and link.sent[-1].type == mavlink.MAV_MISSION_OPERATION_CANCELLED
    assert not link.server.upload_in_progress and link.store.items() == ()


def test_client_refuses_more_items_than_mission_count_can_carry():
    link = LoopbackLink()
    with pytest.raises(MissionRejected, match="65536 items is more than MISSION_COUNT can carry"):
        MissionClient(link, 1).upload([MissionItem(seq=0, command=WP)] * 65536)
    assert link.sent == []


def test_client_vehicle_rejection_keeps_previous_mission():
    link = LoopbackLink()
    client = MissionClient(link, 1, timeouts=FAST)
    client.upload(mission(3))
    bad = [*mission(4), MissionItem(seq=4, command=WP, frame=mavlink.MAV_FRAME_GLOBAL, x=0.0, y=200.0)]
    with pytest.raises(MissionRejected) as info:
        client.upload(bad, check_items=False)
    assert info.value.item_seq == 4 and info.value.result == "MAV_MISSION_INVALID_PARAM6_Y"
    assert len(client.download()) == 3


def test_client_lost_final_ack_is_settled_by_verification():
    link = LoopbackLink()
    link.drop = lambda msg: False
    original = link._to_gcs

    def lose_acks(msg):
        if msg.get_type() != "MISSION_ACK":
            original(msg)

    link._to_gcs = lose_acks
    report = MissionClient(link, 1, timeouts=FAST).upload(mission(4))
    assert report.verified and not report.ack_received
    link._to_gcs = original


def test_client_upload_timeout_when_nothing_answers():
    link = LoopbackLink()
    link.drop = lambda msg: True
    with pytest.raises(MissionTransferTimeout, match="no MISSION_REQUEST for MISSION_COUNT 2 after .* sends in 0.3 s"):
        MissionClient(link, 1, timeouts=FAST).upload(mission(2))


def test_client_cancel_sends_operation_cancelled():
    link = LoopbackLink()
    cancel = threading.Event()
    link.drop = lambda msg: msg.get_type() == "MISSION_ITEM_INT"  # the upload stalls at item 0
    timer = threading.Timer(0.05, cancel.set)
    timer.start()
    with pytest.raises(MissionCancelled) as info:
        MissionClient(link, 1, timeouts=MissionTimeouts(item_s=5.0)).upload(mission(3), cancel=cancel)
    timer.join()
    assert info.value.vehicle_state == KEEPS_PREVIOUS
    assert link.sent[-1].get_type() == "MISSION_ACK"
    assert link.sent[-1].type == mavlink.MAV_MISSION_OPERATION_CANCELLED
    assert not link.server.upload_in_progress  # the vehicle ended its side too


def test_client_verify_detects_a_vehicle_that_alters_items():
    link = LoopbackLink()
    real = link.server.download_item

    def altered(mission_type, seq):
        item = real(mission_type, seq)
        return replace(item, param2=9.0) if seq == 2 else item

    link.server.download_item = altered
    with pytest.raises(MissionVerifyFailed, match="item 2: param2 sent 0.0, vehicle holds 9.0"):
        MissionClient(link, 1, timeouts=FAST).upload(mission(3))


def test_two_clients_of_one_vehicle_take_turns():
    link = LoopbackLink()
    first, second = MissionClient(link, 1, timeouts=FAST), MissionClient(link, 1, timeouts=FAST)
    results, busy_seen = [], []

    def upload(client, n):
        results.append(client.upload(mission(n), progress=lambda *_: busy_seen.append(second.busy)).items)

    assert not first.busy
    threads = [threading.Thread(target=upload, args=(c, n)) for c, n in ((first, 30), (second, 40))]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(10)
    assert sorted(results) == [30, 40]  # neither upload was refused or confused by the other
    assert busy_seen and all(busy_seen) and not first.busy  # shared: busy for every client of the vehicle
    assert len(link.store.items()) in (30, 40)


def test_client_ignores_other_systems():
    link = LoopbackLink()
    client = MissionClient(link, 2, timeouts=FAST)  # vehicle 2 is not on this link; vehicle 1 answers
    with pytest.raises(MissionError):
        client.download()


def test_a_download_that_never_ends_fails_at_the_overall_bound():
    """A vehicle that announces 65,535 items and answers every request slowly (issue 8): the download ends after
    MissionTimeouts.total_s, saying how far it got, and tells the vehicle it is over."""
    t = DownloadTransfer(target_system=1, timeouts=MissionTimeouts(total_s=20.0))
    t.start(0.0)
    now = 0.1
    out = t.on_message(count(65535), now)
    while t.running and now < 100.0:
        seq = out[-1].seq if out else 0
        now += 0.5
        out = t.on_message(item_msg(mission(seq + 1)[seq]), now) + t.on_tick(now)
    assert isinstance(t.error, MissionTransferTimeout) and now == pytest.approx(20.0, abs=0.6)
    assert "the overall bound (total_s)" in str(t.error) and "of 65535 items done" in str(t.error)
    assert types(out)[-1:] == ["MISSION_ACK"] and out[-1].type == mavlink.MAV_MISSION_OPERATION_CANCELLED


def test_download_with_8_requests_in_flight_times_each_item_against_its_own_request():
    """A slow radio link (120 ms each way, answers serialised 20 ms apart on the way back): the round-trip estimate
    stays near the true one and the resend timer well above it, instead of collapsing to the gaps between answers
    (each answer timed from the latest request sent)."""
    n, one_way, per_answer = 100, 0.12, 0.02
    items = mission(n)
    t = DownloadTransfer(target_system=1, timeouts=TIMEOUTS, window=8)
    in_flight: list[tuple[float, object]] = []  # (arrival time at the ground station, message)
    link_free = 0.0  # when the downlink has sent the previous answer
    true_rtts: list[float] = []

    def send(out, now: float) -> None:
        nonlocal link_free
        for msg in out:
            if msg.get_type() == "MISSION_REQUEST_LIST":
                answer = count(n)
            elif msg.get_type() == "MISSION_REQUEST_INT":
                answer = item_msg(items[msg.seq])
            else:
                continue
            link_free = max(now + one_way, link_free) + per_answer
            arrival = link_free + one_way
            true_rtts.append(arrival - now)
            in_flight.append((arrival, answer))

    now = 0.0
    send(t.start(now), now)
    for _ in range(10_000):
        if not t.running or not in_flight:
            break
        in_flight.sort(key=lambda pair: pair[0])
        now, msg = in_flight.pop(0)
        send(t.on_message(msg, now) + t.on_tick(now), now)
    assert t.status is TransferStatus.DONE and t.resends == 0
    true_mean = sum(true_rtts) / len(true_rtts)
    assert max(true_rtts) > 1.4 * min(true_rtts)  # a queue builds up: requests answered later than the first
    assert t.srtt_s == pytest.approx(true_mean, rel=0.3)
    assert t.min_rtt_s == pytest.approx(min(true_rtts), rel=0.01)
    assert t._computed_rto() >= 1.5 * min(true_rtts)  # the floor tied to the link


def test_download_does_not_time_an_item_that_was_requested_twice():
    """Karn's rule per item: an answer to a re-requested item could answer either request, so it is not a sample."""
    items = mission(3)
    t = DownloadTransfer(target_system=1, timeouts=TIMEOUTS, window=2)
    t.start(0.0)
    t.on_message(count(3), 0.2)  # a 0.2 s round trip
    assert t.srtt_s == pytest.approx(0.2)
    assert [m.seq for m in t.on_tick(0.2 + 0.5)] == [0, 1]  # nothing came back: both asked again
    (request,) = t.on_message(item_msg(items[0]), 0.75)  # 50 ms after the second request, 550 ms after the first
    assert request.seq == 2 and t.srtt_s == pytest.approx(0.2)  # ambiguous: not sampled
    assert t.on_message(item_msg(items[1]), 0.76) == [] and t.srtt_s == pytest.approx(0.2)
    t.on_message(item_msg(items[2]), 0.75 + 0.3)  # requested once: a sample of 0.3 s
    assert t.status is TransferStatus.DONE and t.srtt_s == pytest.approx(0.875 * 0.2 + 0.125 * 0.3)
