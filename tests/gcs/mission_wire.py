"""Shared by the mission-protocol unit tests: messages as the vehicle (system 1, component 1) sends them, test
missions, and a driver that ticks a transfer with nothing arriving."""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.mission_protocol import MissionTimeouts
from gcs.mission_upload import UploadTransfer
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


def run_until_done(t, now: float, step: float = 0.01, limit_s: float = 60.0) -> tuple[list, float]:
    """Tick a transfer with nothing arriving until it ends; the messages it sent and the time it ended."""
    sends = []
    end = now + limit_s
    while t.running and now < end:
        now = round(now + step, 6)
        sends += t.on_tick(now)
    return sends, now
