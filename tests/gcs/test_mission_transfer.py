"""The clear and set-current state machines and the timing value object with a fake clock and a list as sender
(the upload and download ones are tests/gcs/test_mission_upload.py and test_mission_download.py), then MissionClient
over an in-process loopback to the simulator's own vehicle-side MissionServer (sim.mission_server, an independent
implementation)."""

from __future__ import annotations

import threading
import time
from dataclasses import replace

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.errors import MissionCancelled, MissionError, MissionRejected, MissionTransferTimeout, MissionVerifyFailed
from gcs.mission_compare import compare_missions
from gcs.mission_protocol import (
    KEEPS_PREVIOUS,
    ClearTransfer,
    MissionTimeouts,
    SetCurrentTransfer,
    TransferStatus,
)
from gcs.mission_transfer import MissionClient
from gcs.mission_upload import UploadTransfer
from sim.mission_server import MissionServer, MissionStore
from tests.gcs.mission_wire import (
    TIMEOUTS,
    WP,
    ack,
    from_vehicle,
    item_msg,
    mission,
    run_until_done,
    types,
)
from usvcore.mission import MissionItem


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
