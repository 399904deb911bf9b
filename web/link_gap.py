"""What happened while a boat's link was down: the gap's report for the crew once the link is back.

A flight controller keeps no log a ground station can ask for its STATUSTEXTs, so the report is made of what did
get through: the STATUSTEXTs heard from the last HEARTBEAT before the loss (a fading link still carries some)
until ``SETTLE_S`` after the return (the failsafe's own texts, "GCS Failsafe Cleared"), every MISSION_CURRENT change
in that time, and the mode, armed state and current item before and after. The item the boat holds after the gap
is the one Resume continues from.

``GapLog`` is pure (messages and link events in, with the caller's clocks); ``GapWatch`` feeds it from a
connection for one system id (receive thread: quick).
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.connection import Connection, LinkState, Message, VehicleLink
from gcs.statustext import StatusTextJoiner
from usvcore.rover_modes import mode_name

#: after the link returns, texts and MISSION_CURRENT changes this long still belong to the gap (the FC's reports)
SETTLE_S = 10.0
RECENT_TEXTS = 20  # kept before a loss is noticed (5 s after the last HEARTBEAT): the first texts of the gap
MAX_GAP_TEXTS = 50
MAX_GAPS = 5


@dataclass
class VehicleFacts:
    mode: str | None = None
    armed: bool | None = None
    mission_seq: int | None = None

    def to_dict(self) -> dict[str, Any]:
        return {"mode": self.mode, "armed": self.armed, "mission_seq": self.mission_seq}


@dataclass
class Gap:
    started_at: float  # wall time of the last HEARTBEAT before the loss
    before: VehicleFacts
    noticed_at: float  # wall time the link was declared LOST
    ended_at: float | None = None  # wall time of the HEARTBEAT that brought it back
    after: VehicleFacts = field(default_factory=VehicleFacts)
    texts: list[dict[str, Any]] = field(default_factory=list)  # {"at", "severity", "text"}
    mission_current: list[dict[str, Any]] = field(default_factory=list)  # {"at", "seq"}: each change

    def settled(self, now: float) -> bool:
        return self.ended_at is not None and now - self.ended_at >= SETTLE_S

    def to_dict(self, now: float) -> dict[str, Any]:
        end = self.ended_at if self.ended_at is not None else now
        return {
            "started_at": self.started_at, "noticed_at": self.noticed_at, "ended_at": self.ended_at,
            "duration_s": round(end - self.started_at, 1), "open": self.ended_at is None,
            "settled": self.settled(now), "before": self.before.to_dict(), "after": self.after.to_dict(),
            "texts": list(self.texts), "mission_current": list(self.mission_current),
            "resume_item": self.after.mission_seq if self.ended_at is not None else None,
        }  # fmt: skip


class GapLog:
    """Gaps of one boat's link (see the module doc); the newest ``MAX_GAPS`` kept."""

    def __init__(self) -> None:
        self.facts = VehicleFacts()
        self.last_heartbeat_at: float | None = None
        self._recent: deque[dict[str, Any]] = deque(maxlen=RECENT_TEXTS)
        self.gaps: deque[Gap] = deque(maxlen=MAX_GAPS)

    @property
    def current(self) -> Gap | None:
        """The gap open now or still settling (its texts still collected)."""
        return self.gaps[-1] if self.gaps else None

    def heartbeat(self, mode: str | None, armed: bool, at: float) -> None:
        self.facts.mode, self.facts.armed = mode, armed
        self.last_heartbeat_at = at
        gap = self.current
        if gap is not None and gap.ended_at is not None and not gap.settled(at):
            gap.after.mode, gap.after.armed = mode, armed

    def mission_current(self, seq: int, at: float) -> None:
        changed = seq != self.facts.mission_seq
        self.facts.mission_seq = seq
        gap = self.current
        if gap is None or gap.settled(at):
            return
        if gap.ended_at is not None:
            gap.after.mission_seq = seq
        if changed or not gap.mission_current:
            gap.mission_current.append({"at": at, "seq": seq})

    def text(self, severity: str, text: str, at: float) -> None:
        entry = {"at": at, "severity": severity, "text": text}
        self._recent.append(entry)
        gap = self.current
        if gap is not None and not gap.settled(at) and len(gap.texts) < MAX_GAP_TEXTS:
            gap.texts.append(entry)

    def lost(self, at: float) -> None:
        start = self.last_heartbeat_at if self.last_heartbeat_at is not None else at
        gap = Gap(start, VehicleFacts(**vars(self.facts)), at)
        gap.texts = [e for e in self._recent if e["at"] >= start][-MAX_GAP_TEXTS:]
        self.gaps.append(gap)

    def regained(self, at: float) -> None:
        gap = self.current
        if gap is None or gap.ended_at is not None:
            return
        gap.ended_at = at
        gap.after = VehicleFacts(**vars(self.facts))

    def report(self, now: float) -> dict[str, Any] | None:
        gap = self.current
        return None if gap is None else gap.to_dict(now)


_SEVERITY = {v: k.removeprefix("MAV_SEVERITY_") for k, v in vars(mavlink).items()
             if k.startswith("MAV_SEVERITY_") and isinstance(v, int)}  # fmt: skip


class GapWatch:
    """A ``GapLog`` fed from ``conn`` for ``system_id``'s flight controller; ``on_change`` after each link event."""

    TYPES = ("HEARTBEAT", "MISSION_CURRENT", "STATUSTEXT")

    def __init__(self, conn: Connection, system_id: int, on_change: Callable[[], None] = lambda: None,
                 wall: Callable[[], float] = time.time) -> None:  # fmt: skip
        self.system_id = system_id
        self.log = GapLog()
        self._wall = wall
        self._on_change = on_change
        self._lock = threading.Lock()
        self._joiner = StatusTextJoiner()
        self._unsubscribe = conn.subscribe(self._on_message, self.TYPES)
        self._unsubscribe_link = conn.subscribe_link(self._on_link)

    def report(self) -> dict[str, Any] | None:
        with self._lock:
            return self.log.report(self._wall())

    def close(self) -> None:
        self._unsubscribe()
        self._unsubscribe_link()

    def _on_message(self, msg: Message) -> None:  # receive thread: quick
        if msg.get_srcSystem() != self.system_id or msg.get_srcComponent() != mavlink.MAV_COMP_ID_AUTOPILOT1:
            return
        now = self._wall()
        kind = msg.get_type()
        with self._lock:
            if kind == "HEARTBEAT":
                armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
                self.log.heartbeat(mode_name(int(msg.custom_mode)), armed, now)
            elif kind == "MISSION_CURRENT":
                self.log.mission_current(int(msg.seq), now)
            else:
                text = self._joiner.feed(msg)
                if text is not None:
                    self.log.text(_SEVERITY.get(int(msg.severity), str(msg.severity)), text, now)

    def _on_link(self, link: VehicleLink) -> None:
        if link.system_id != self.system_id:
            return
        now = self._wall()
        with self._lock:
            if link.state is LinkState.LOST:
                self.log.lost(now)
            elif link.state is LinkState.REGAINED:
                self.log.regained(now)
        self._on_change()


__all__ = ["SETTLE_S", "Gap", "GapLog", "GapWatch", "VehicleFacts"]
