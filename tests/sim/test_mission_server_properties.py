"""MissionServer properties (hypothesis): over any lossy channel an upload ends in the new mission or the old one,
never a mix; any sequence of mission messages keeps the store consistent."""

from __future__ import annotations

import random
from dataclasses import replace

from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim.mission_server import DEFAULT_ITEM_TIMEOUT_S, DEFAULT_MAX_RETRIES, FENCE, MISSION, RALLY, UploadEnd
from tests.sim.mission_rig import Rig, count, upload, waypoint


# --- property: any lossy channel ends in the new mission or the old one, never a mix ---------------------------
@settings(max_examples=60, deadline=None)
@given(
    n_items=st.integers(min_value=1, max_value=12),
    drop=st.floats(min_value=0.0, max_value=0.6),
    duplicate=st.floats(min_value=0.0, max_value=0.3),
    seed=st.integers(min_value=0, max_value=2**32 - 1),
)
def test_upload_over_a_lossy_channel_is_all_or_nothing(n_items, drop, duplicate, seed):
    rng = random.Random(seed)
    rig = Rig()
    old = [waypoint(0), waypoint(1, 10.0)]
    upload(rig, old)
    stored_old = rig.store.mission
    new = [waypoint(seq, 20.0 + seq) for seq in range(n_items)]

    def channel(msgs):
        """What survives the radio: each message dropped, or delivered once or twice."""
        out = []
        for msg in msgs:
            if rng.random() < drop:
                continue
            out.extend([msg] * (2 if rng.random() < duplicate else 1))
        return out

    # a spec-following GCS: repeat COUNT until the first request, the last item when no ACK comes (1.5 s, 5 times)
    rig.take()
    to_vehicle = channel([count(n_items)])
    last_sent, silent_s, retries, gcs_ack = count(n_items), 0.0, 0, None
    for _ in range(2000):  # 0.1 s steps: bounded
        for msg in to_vehicle:
            rig.feed(msg)
        to_vehicle = []
        rig.clock.t += 0.1
        rig.server.tick()
        replies = channel([m for _, m in rig.take()])
        silent_s = 0.0 if replies else silent_s + 0.1
        for reply in replies:
            if reply.get_type() == "MISSION_ACK" and reply.type != mavlink.MAV_MISSION_INVALID_SEQUENCE:
                gcs_ack = reply  # INVALID_SEQUENCE answers a duplicate item; the upload goes on
            elif reply.get_type() == "MISSION_REQUEST_INT" and gcs_ack is None:
                last_sent = new[reply.seq].to_int_message(1, 1)
                to_vehicle.append(last_sent)
        if gcs_ack is not None:
            break
        if silent_s >= 1.5:
            if retries == 5:
                break
            retries, silent_s = retries + 1, 0.0
            to_vehicle = channel([last_sent])
    for _ in range(DEFAULT_MAX_RETRIES + 1):  # let any vehicle-side transfer run out of retries
        rig.clock.t += DEFAULT_ITEM_TIMEOUT_S
        rig.server.tick()
    assert not rig.server.upload_in_progress
    stored = rig.store.mission
    assert stored in (stored_old, tuple(replace(i, current=0) for i in new))
    assert rig.store.version in (1, 2)
    if drop == 0.0:
        assert gcs_ack is not None and gcs_ack.type == mavlink.MAV_MISSION_ACCEPTED
    if gcs_ack is not None:
        assert gcs_ack.type in (mavlink.MAV_MISSION_ACCEPTED, mavlink.MAV_MISSION_OPERATION_CANCELLED)
    if gcs_ack is not None and gcs_ack.type == mavlink.MAV_MISSION_ACCEPTED:
        assert [round(i.x, 6) for i in stored] == [round(i.x, 6) for i in new]
    if stored != stored_old:
        assert rig.server.last_upload_end is UploadEnd.ACCEPTED


# --- property: no sequence of mission messages, however wrong, makes the server raise or break the store -------
_U16, _I16, _I32 = st.integers(0, 2**16 - 1), st.integers(-(2**15), 2**15 - 1), st.integers(-(2**31), 2**31 - 1)
_F = st.floats(allow_nan=True, allow_infinity=True, width=32)
_TYPE = st.sampled_from([MISSION, FENCE, RALLY, mavlink.MAV_MISSION_TYPE_ALL, 7])
_SEQ = st.one_of(st.integers(0, 6), _U16)
_MESSAGES = st.one_of(
    st.builds(lambda n, t: mavlink.MAVLink_mission_count_message(1, 1, n, t), _SEQ, _TYPE),
    st.builds(lambda a, b, t: mavlink.MAVLink_mission_write_partial_list_message(1, 1, a, b, t), _I16, _I16, _TYPE),
    st.builds(
        lambda seq, frame, cmd, p1, x, y, z, t: mavlink.MAVLink_mission_item_int_message(
            1, 1, seq, frame, cmd, 0, 1, p1, 0, 0, 0, x, y, z, t
        ),
        _SEQ, st.integers(0, 255), st.sampled_from([16, 177, 178, 20, 5100, 5001, 12345]), _F, _I32, _I32, _F, _TYPE,
    ),
    st.builds(
        lambda seq, frame, x, y, t: mavlink.MAVLink_mission_item_message(
            1, 1, seq, frame, 16, 0, 1, 0, 0, 0, 0, x, y, 0, t
        ),
        _SEQ, st.integers(0, 255), _F, _F, _TYPE,
    ),
    st.builds(lambda t: mavlink.MAVLink_mission_request_list_message(1, 1, t), _TYPE),
    st.builds(lambda s, t: mavlink.MAVLink_mission_request_int_message(1, 1, s, t), _SEQ, _TYPE),
    st.builds(lambda s, t: mavlink.MAVLink_mission_request_message(1, 1, s, t), _SEQ, _TYPE),
    st.builds(lambda t: mavlink.MAVLink_mission_clear_all_message(1, 1, t), _TYPE),
    st.builds(lambda s: mavlink.MAVLink_mission_set_current_message(1, 1, s), _SEQ),
    st.builds(lambda r, t: mavlink.MAVLink_mission_ack_message(1, 1, r, t), st.integers(0, 15), _TYPE),
)  # fmt: skip


@settings(max_examples=150, deadline=None)
@given(st.lists(st.tuples(_MESSAGES, st.sampled_from([(255, "gcs"), (254, "other")]), st.floats(0, 3)), max_size=40))
def test_any_sequence_of_mission_messages_keeps_the_store_consistent(steps):
    rig = Rig()
    rig.store.max_items = 8
    for msg, (system, link), dt in steps:
        rig.feed(msg, link=link, src_system=system)
        rig.clock.t += dt
        rig.server.tick()
    for mission_type in (MISSION, FENCE, RALLY):
        items = rig.store.items(mission_type)
        assert len(items) <= rig.store.max_items
        assert [i.seq for i in items] == list(range(len(items)))
        assert all(i.mission_type == mission_type for i in items)
    assert 0 <= rig.store.current_seq < rig.store.download_count(MISSION)
    for _, sent in rig.sent:
        sent.pack(mavlink.MAVLink(None))  # everything we answered is a valid MAVLink message
