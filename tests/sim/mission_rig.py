"""The MissionServer test rig: a fake clock, a recording sender, messages through a real MAVLink pack/parse (so
source ids and field types are those a link delivers), and the helpers the mission-server tests share."""

from __future__ import annotations

from dataclasses import replace

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim.mission_server import MISSION, MissionServer, MissionStore
from usvcore.mission import MissionItem

GCS = 255  # the uploader's system id
GCS_COMP = mavlink.MAV_COMP_ID_MISSIONPLANNER
HOME = MissionItem(seq=0, command=mavlink.MAV_CMD_NAV_WAYPOINT, frame=mavlink.MAV_FRAME_GLOBAL, x=47.5, y=-122.1)


def wire(msg, src_system: int = GCS, src_component: int = GCS_COMP):
    """``msg`` as a link would deliver it: packed with a source id and parsed back."""
    sender = mavlink.MAVLink(None, srcSystem=src_system, srcComponent=src_component)
    receiver = mavlink.MAVLink(None)
    return receiver.parse_char(msg.pack(sender))


class FakeClock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


class Rig:
    """A MissionServer with everything it sends recorded as (link, message)."""

    def __init__(self, **kwargs) -> None:
        self.clock = FakeClock()
        self.sent: list[tuple[object, object]] = []
        self.changes = 0
        self.currents: list[int] = []
        self.store = MissionStore()
        self.server = MissionServer(
            self.store,
            clock=self.clock,
            send=lambda link, msg: self.sent.append((link, msg)),
            on_changed=self._changed,
            home=lambda: HOME,
            on_current=self.currents.append,
            **kwargs,
        )

    def _changed(self) -> None:
        self.changes += 1

    def feed(self, msg, link: object = "gcs", src_system: int = GCS) -> None:
        self.server.handle(link, wire(msg, src_system))

    def take(self) -> list[tuple[object, object]]:
        out, self.sent = self.sent, []
        return out

    def last(self):
        return self.sent[-1][1]

    def last_ack(self):
        return next(m for _, m in reversed(self.sent) if m.get_type() == "MISSION_ACK")


def waypoint(seq: int, lat: float = 47.6, lon: float = -122.2, frame: int = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT):
    return MissionItem(seq=seq, command=mavlink.MAV_CMD_NAV_WAYPOINT, frame=frame, x=lat, y=lon, z=10.0)


def count(n: int, mission_type: int = MISSION):
    return mavlink.MAVLink_mission_count_message(1, 1, n, mission_type)


def upload(rig: Rig, items, mission_type: int = MISSION, link: object = "gcs") -> None:
    rig.feed(count(len(items), mission_type), link)
    for item in items:
        rig.feed(replace(item, mission_type=mission_type).to_int_message(1, 1), link)
