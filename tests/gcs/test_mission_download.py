"""The mission-download state machine (gcs.mission_download) with a fake clock and a list as sender: retries,
out-of-order and duplicate items, the request window, the fallback to MISSION_REQUEST and the overall bound."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.errors import MissionRejected, MissionTransferTimeout
from gcs.mission_download import DownloadTransfer
from gcs.mission_protocol import (
    TOTAL_SCALE_MAX,
    UNCHANGED,
    MissionTimeouts,
    TransferStatus,
)
from tests.gcs.mission_wire import (
    TIMEOUTS,
    ack,
    count,
    item_msg,
    mission,
    run_until_done,
    types,
)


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


def test_download_also_asks_with_mission_request_when_int_form_is_unanswered():
    t = download()
    t.start(0.0)
    t.on_message(count(1), 0.1)
    sent, _ = run_until_done(t, 0.1, limit_s=2.0)
    assert types(sent)[:3] == ["MISSION_REQUEST_INT", "MISSION_REQUEST_INT", "MISSION_REQUEST"]
    assert "MISSION_REQUEST_INT" in types(sent)[3:], "the INT form is still asked for"


def _asked_in_both_forms() -> DownloadTransfer:
    t = download()
    t.start(0.0)
    t.on_message(count(2), 0.1)
    now = 0.1
    while not t.both_forms and now < 5.0:  # the first requests lost
        now = round(now + 0.01, 6)
        t.on_tick(now)
    assert t.both_forms
    return t


def test_a_float_answer_is_asked_again_in_int_once_the_vehicle_speaks_int():
    """On a lossy link the float answer may come first; the vehicle speaks INT, so nothing is kept in float32."""
    items = mission(2)
    t = _asked_in_both_forms()
    t.on_message(item_msg(items[0], as_int=False), 1.0)
    out = t.on_message(item_msg(items[1], as_int=True), 1.1)
    assert types(out) == ["MISSION_REQUEST_INT"] and out[0].seq == 0, "item 0 again, in INT only"
    assert t.on_message(item_msg(items[0], as_int=False), 1.2) == [], "a late float answer is not kept"
    t.on_message(item_msg(items[0], as_int=True), 1.3)
    assert t.status is TransferStatus.DONE and t.result.int_form
    assert [(i.x, i.y) for i in t.result.items] == [(i.x, i.y) for i in items]


def test_a_vehicle_that_answers_only_the_float_form_is_read_in_float():
    items = mission(2)
    t = _asked_in_both_forms()
    t.on_message(item_msg(items[0], as_int=False), 1.0)
    t.on_message(item_msg(items[1], as_int=False), 1.1)
    assert t.status is TransferStatus.DONE and not t.result.int_form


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
    _, ended = run_until_done(t, 0.2)
    assert t.error.item_seq == 1 and "item 1 never arrived after " in str(t.error)
    assert str(t.error).endswith(
        "s of its request (1 of 3 received; MISSION_REQUEST_LIST sent again once); the vehicle's mission is unchanged"
    )
    assert ended == pytest.approx(0.2 + 9.0, abs=0.02)  # the restart costs a silent vehicle no extra time


def test_a_download_that_never_ends_fails_at_the_overall_bound():
    """A vehicle that announces 65,535 items and answers every request slowly (issue 8): the download ends after
    MissionTimeouts.total_s -- scaled to the item count and round trip, but at most TOTAL_SCALE_MAX times --
    saying how far it got, and tells the vehicle it is over."""
    t = DownloadTransfer(target_system=1, timeouts=MissionTimeouts(total_s=20.0))
    t.start(0.0)
    now = 0.1
    out = t.on_message(count(65535), now)
    while t.running and now < 200.0:
        seq = out[-1].seq if out else 0
        now += 0.5
        out = t.on_message(item_msg(mission(seq + 1)[seq]), now) + t.on_tick(now)
    assert isinstance(t.error, MissionTransferTimeout) and now == pytest.approx(TOTAL_SCALE_MAX * 20.0, abs=0.6)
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
    assert max(true_rtts) > 1.25 * min(true_rtts)  # a queue builds up: requests answered later than the first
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


# --- restart: the vehicle dropped its session -------------------------------------------------------------------
def stall_until_restart(t: DownloadTransfer, now: float) -> tuple[list, float]:
    """Tick with nothing arriving until the download sends MISSION_REQUEST_LIST again (bounded)."""
    sends: list = []
    for _ in range(10_000):
        now = round(now + 0.01, 6)
        sends = t.on_tick(now)
        if "MISSION_REQUEST_LIST" in types(sends):
            return sends, now
    raise AssertionError("no restart within 100 s")


def five_of_six(**kw) -> tuple[DownloadTransfer, list, list]:
    """A download of 6 items whose vehicle sent items 0..4 and then fell silent (the last request is for 5)."""
    items = mission(6)
    t = DownloadTransfer(target_system=1, target_component=1, timeouts=TIMEOUTS, window=1, **kw)
    t.start(0.0)
    out = t.on_message(count(6), 0.1)
    for seq in range(5):
        assert [m.seq for m in out] == [seq]
        out = t.on_message(item_msg(items[seq]), 0.2)
    assert [m.seq for m in out] == [5]
    return t, items, out


def test_an_item_unanswered_for_a_third_of_the_bound_sends_request_list_again_and_starts_over_from_item_0():
    """MAVSDK drops its session ~2 s after the last request (and PX4 after its protocol timeout); its next session
    serves items from 0 in order only, so the download asks for all of them again."""
    t, items, _ = five_of_six()
    sends, when = stall_until_restart(t, 0.2)
    assert types(sends) == ["MISSION_REQUEST_LIST"] and t.restarts == 1
    assert when == pytest.approx(0.2 + 9.0 / 3, abs=0.6)  # a third of the give-up time, at the next resend
    assert t.on_message(item_msg(items[5]), when + 0.01) == []  # a late item of the old session: not taken now
    out = t.on_message(count(6), when + 0.02)
    for seq in range(6):
        assert [m.seq for m in out] == [seq] and types(out) == ["MISSION_REQUEST_INT"]
        out = t.on_message(item_msg(items[seq]), when + 0.03)
    assert types(out) == ["MISSION_ACK"] and t.status is TransferStatus.DONE
    assert [round(i.x, 7) for i in t.result.items] == [round(i.x, 7) for i in items]


def test_a_restart_keeps_the_items_of_a_vehicle_that_answers_any_item_when_the_count_is_the_same():
    t, items, _ = five_of_six(any_order=True)
    _, when = stall_until_restart(t, 0.2)
    out = t.on_message(count(6), when + 0.02)
    assert [m.seq for m in out] == [5]  # resumes at the missing item
    assert types(t.on_message(item_msg(items[5]), when + 0.03)) == ["MISSION_ACK"]
    assert t.status is TransferStatus.DONE and len(t.result.items) == 6 and t.restarts == 1


def test_a_restart_with_another_count_starts_over_even_on_a_vehicle_that_answers_any_item():
    """Another count means the mission changed: nothing of the old one is kept."""
    t, _, _ = five_of_six(any_order=True)
    _, when = stall_until_restart(t, 0.2)
    changed = mission(3)
    out = t.on_message(count(3), when + 0.02)
    for seq in range(3):
        assert [m.seq for m in out] == [seq]
        out = t.on_message(item_msg(changed[seq]), when + 0.03)
    assert types(out) == ["MISSION_ACK"] and len(t.result.items) == 3


def test_restarts_are_bounded_then_the_download_fails_naming_the_item():
    """A vehicle that answers MISSION_REQUEST_LIST but never the item: two restarts, then the clear error."""
    t, _, _ = five_of_six()
    now = 0.2
    for restart in (1, 2):
        _, now = stall_until_restart(t, now)
        assert t.restarts == restart
        out = t.on_message(count(6), now + 0.01)
        now += 0.01
        for seq in range(5):  # the new session serves 0..4 again, then 5 stays unanswered
            out = t.on_message(item_msg(mission(6)[seq]), now)
        assert [m.seq for m in out] == [5]
    sends, ended = run_until_done(t, now)
    assert "MISSION_REQUEST_LIST" not in types(sends) and t.status is TransferStatus.FAILED
    assert ended == pytest.approx(now + 9.0, abs=0.02)
    assert isinstance(t.error, MissionTransferTimeout) and t.error.item_seq == 5
    assert "item 5 never arrived after " in str(t.error)
    assert "(5 of 6 received; MISSION_REQUEST_LIST sent again 2 times)" in str(t.error)


def test_a_download_that_keeps_progressing_never_restarts():
    """Items arriving (however slowly, within a third of the bound each) are progress: no MISSION_REQUEST_LIST."""
    items = mission(4)
    t = DownloadTransfer(target_system=1, target_component=1, timeouts=TIMEOUTS, window=1)
    t.start(0.0)
    out, now = t.on_message(count(4), 0.1), 0.1
    sent = []
    for seq in range(4):
        for _ in range(250):  # 2.5 s of resends before each answer
            now = round(now + 0.01, 6)
            sent += t.on_tick(now)
        out = t.on_message(item_msg(items[seq]), now)
    assert types(out) == ["MISSION_ACK"] and t.restarts == 0 and "MISSION_REQUEST_LIST" not in types(sent)
