"""The vehicle side of the MAVLink mission protocol (https://mavlink.io/en/services/mission.html), as ArduPilot
Rover does it. No sockets here: the flight controller hands in received messages with ``handle`` and gives a
``send`` callable; the server answers through it.

What this implements

- Upload (GCS -> vehicle): MISSION_COUNT, then the vehicle requests every item with MISSION_REQUEST_INT (or
  MISSION_REQUEST once the peer has shown it speaks the deprecated MISSION_ITEM), addressed to the uploader's
  system/component, in order. Items may come as MISSION_ITEM_INT or MISSION_ITEM; only the one requested is taken,
  any other (a duplicate, one ahead or past the count) gets MISSION_ACK INVALID_SEQUENCE and the upload goes on, as
  ArduPilot's MissionItemProtocol does. Each is checked
  with ``usvcore.mission.check_item`` (each command's parameter descriptions: a refusal names the field,
  MAV_MISSION_INVALID_PARAM1..7, with a STATUSTEXT; a DO_JUMP must target an item 1..count-1, else ERROR). A missing
  item is re-requested every ``item_timeout_s`` (wall clock), at most ``max_retries`` times, then the upload ends
  with MISSION_ACK OPERATION_CANCELLED; so it does too once the uploader has sent nothing for ``upload_timeout_s``
  (5 s), so that a MISSION_COUNT followed by silence holds off other uploaders and arming only that long. The
  stored mission is replaced only when the last item has arrived (MISSION_ACK ACCEPTED): a failed upload leaves
  the old mission.
  COUNT 0 clears. COUNT above ``max_items`` -> NO_SPACE; a second
  uploader while one is running -> DENIED; a peer's MISSION_ACK during its upload cancels it. If the uploader sends
  an item again shortly after the upload ended, its final MISSION_ACK was lost, and it is sent again.
- Partial upload (MISSION_WRITE_PARTIAL_LIST start..end, as MAVProxy's ``wp update`` / ``wp changealt`` use it):
  the same exchange for those items only; they replace that slice of the stored list, end may be one past the
  last item (appended), as ArduPilot; another range -> MAV_MISSION_ERROR.
- Download (vehicle -> GCS): MISSION_REQUEST_LIST -> MISSION_COUNT; MISSION_REQUEST_INT / MISSION_REQUEST are
  answered statelessly, in any order and as often as asked, and no final MISSION_ACK is waited for (MAVProxy sends
  none after ``wp list``). As ArduPilot: item 0 of the MISSION list is the current home, *_INT frames come back
  as their plain twins (``PLAIN_FRAME``, 6 -> 3), and the MISSION list always has at least the home item. A list that
  is being uploaded can still be read (the old one, whole); ArduPilot answers DENIED there.
- MISSION_CLEAR_ALL (also MAV_MISSION_TYPE_ALL), MISSION_SET_CURRENT -> MISSION_CURRENT to every link,
  ``item_reached`` -> MISSION_ITEM_REACHED to every link.
- mission_type: MISSION, FENCE and RALLY are all stored (FENCE and RALLY as simple lists whose items must be the
  fence / rally commands; a complete FENCE list must also be a usable fence, ``usvcore.fence_items``: else
  MAV_MISSION_INVALID and a STATUSTEXT); any other type is refused with MAV_MISSION_UNSUPPORTED.

Clock: protocol timeouts measure a peer, and peers run on wall time, so ``clock`` must be a wall clock (e.g.
``time.monotonic``) even when the simulation runs faster than real time.
"""

from __future__ import annotations

import enum
import logging
import math
from collections.abc import Callable, Hashable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim.cli_defaults import DEFAULT_ITEM_TIMEOUT_S, DEFAULT_MAX_RETRIES
from usvcore.fence import FenceError
from usvcore.fence_items import fence_from_items
from usvcore.mission import PLAIN_FRAME, ItemCheck, MissionItem, check_item, command_name

log = logging.getLogger(__name__)

LinkId = Hashable
#: ``send(ALL_LINKS, msg)`` is how the default ``broadcast`` reaches every link.
ALL_LINKS: LinkId = None

DEFAULT_MAX_ITEMS = 2000
#: an upload whose uploader has sent nothing for this long (wall) is cancelled, whatever retries are left: a
#: MISSION_COUNT followed by silence must not hold off other uploaders and arming for long (ArduPilot also times
#: a stalled upload out after a few seconds)
DEFAULT_UPLOAD_TIMEOUT_S = 5.0

MISSION = mavlink.MAV_MISSION_TYPE_MISSION
FENCE = mavlink.MAV_MISSION_TYPE_FENCE
RALLY = mavlink.MAV_MISSION_TYPE_RALLY
ALL_TYPES = mavlink.MAV_MISSION_TYPE_ALL
STORED_TYPES = (MISSION, FENCE, RALLY)

_FENCE_COMMANDS = frozenset(
    {
        mavlink.MAV_CMD_NAV_FENCE_RETURN_POINT,
        mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
        mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
        mavlink.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION,
        mavlink.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
    }
)
_RALLY_COMMANDS = frozenset({mavlink.MAV_CMD_NAV_RALLY_POINT})


class MissionStoreError(ValueError):
    """A call on MissionStore with a bad argument (names the argument and value)."""


def check_mission_type(mission_type: int) -> int:
    if mission_type not in STORED_TYPES:
        raise MissionStoreError(f"mission_type {mission_type!r} is not one of MISSION, FENCE, RALLY (0, 1, 2)")
    return mission_type


def check_for_type(item: MissionItem, mission_type: int) -> ItemCheck:
    """``check_item`` (the command's parameter descriptions) plus the mission-type rule: FENCE/RALLY lists only
    take their own commands."""
    if mission_type == FENCE and item.command not in _FENCE_COMMANDS:
        return ItemCheck(mavlink.MAV_MISSION_UNSUPPORTED, "command", f"item {item.seq}: not a fence command")
    if mission_type == RALLY and item.command not in _RALLY_COMMANDS:
        return ItemCheck(mavlink.MAV_MISSION_UNSUPPORTED, "command", f"item {item.seq}: not a rally point")
    return check_item(item)



@dataclass
class MissionStore:
    """The vehicle's stored lists, one per mission type, a current MISSION item and a change counter.

    ``version`` goes up on every change of any list (upload, clear); the flight controller restarts its navigator
    when it sees a new version. Item 0 of the MISSION list is the home slot (ArduPilot convention).
    """

    max_items: int = DEFAULT_MAX_ITEMS
    version: int = 0
    current_seq: int = 0
    _lists: dict[int, tuple[MissionItem, ...]] = field(default_factory=lambda: {t: () for t in STORED_TYPES})

    def items(self, mission_type: int = MISSION) -> tuple[MissionItem, ...]:
        """The stored items of ``mission_type`` (as uploaded, seq 0..n-1)."""
        return self._lists[check_mission_type(mission_type)]

    @property
    def mission(self) -> tuple[MissionItem, ...]:
        """The MISSION list (item 0 = home slot)."""
        return self._lists[MISSION]

    def replace(self, mission_type: int, items: Sequence[MissionItem], *, keep_current: bool = False) -> None:
        """Replace a whole list at once; items are renumbered 0..n-1 and tagged with ``mission_type``.

        A new MISSION list starts at item 0, unless ``keep_current`` (an edit of some items, as a partial write is)
        and the current item still exists."""
        check_mission_type(mission_type)
        if len(items) > self.max_items:
            raise MissionStoreError(f"{len(items)} items exceed max_items={self.max_items}")
        self._lists[mission_type] = tuple(
            replace(item, seq=seq, mission_type=mission_type, current=0) for seq, item in enumerate(items)
        )
        if mission_type == MISSION and not (keep_current and self.current_seq < len(items)):
            self.current_seq = 0
        self.version += 1

    def clear(self, mission_type: int) -> None:
        """Empty one list, or every list for MAV_MISSION_TYPE_ALL."""
        for t in STORED_TYPES if mission_type == ALL_TYPES else (check_mission_type(mission_type),):
            self._lists[t] = ()
            if t == MISSION:
                self.current_seq = 0
        self.version += 1

    def download_count(self, mission_type: int) -> int:
        """How many items a download returns: the MISSION list always has at least the home item."""
        n = len(self.items(mission_type))
        return max(n, 1) if mission_type == MISSION else n

    def set_current(self, seq: int) -> None:
        if not 0 <= seq < self.download_count(MISSION):
            raise MissionStoreError(f"current seq {seq!r} is outside 0..{self.download_count(MISSION) - 1}")
        self.current_seq = seq


class UploadEnd(enum.Enum):
    """How an upload finished (for logs and tests)."""

    ACCEPTED = "accepted"
    REJECTED = "rejected item"
    TIMED_OUT = "timed out"
    CANCELLED_BY_PEER = "cancelled by peer"
    SUPERSEDED = "restarted by a new MISSION_COUNT"


@dataclass(frozen=True)
class Peer:
    """Who is on the other end: the link a message came in on and its source system/component."""

    link_id: LinkId
    system: int
    component: int

    @classmethod
    def of(cls, link_id: LinkId, msg) -> Peer:
        return cls(link_id, msg.get_srcSystem(), msg.get_srcComponent())


@dataclass
class _Upload:
    """One upload in progress: items ``first .. first + count - 1`` (first > 0 only for a partial write)."""

    peer: Peer
    mission_type: int
    count: int
    first: int = 0
    partial: bool = False  # MISSION_WRITE_PARTIAL_LIST: the items replace a slice of the stored list
    received: dict[int, MissionItem] = field(default_factory=dict)
    use_int: bool = True  # switches to MISSION_REQUEST once the peer sends a MISSION_ITEM
    requested_seq: int = 0
    last_request_s: float = 0.0
    last_heard_s: float = 0.0  # when the uploader last sent us anything for this upload
    retries: int = 0

    def seqs(self) -> range:
        return range(self.first, self.first + self.count)

    def next_missing(self) -> int | None:
        return next((seq for seq in self.seqs() if seq not in self.received), None)


@dataclass(frozen=True)
class _FinalAck:
    """The ACK that ended the last upload, kept to answer the uploader again if that ACK was lost."""

    peer: Peer
    mission_type: int
    result: int
    at_s: float
    seq: int  # the item the upload ended on (the last one, or the one refused)


class MissionServer:
    """The vehicle's mission-protocol endpoint over any number of links.

    Parameters
    ----------
    store
        where the lists live (shared with the flight controller).
    clock
        wall clock in seconds (``time.monotonic``), for the upload re-request timer.
    send
        ``send(link_id, msg)`` queues a pymavlink message on one link (the caller sets the source ids).
    on_changed
        called after any stored list changed (upload accepted, clear); read ``store.version``.
    home
        returns the current home as a MissionItem; it becomes item 0 on download.
    broadcast
        ``broadcast(msg)`` to every link; default ``send(ALL_LINKS, msg)``.
    on_current
        called with the new seq when a GCS sets the current item (MISSION_SET_CURRENT).
    system_id, component_id
        messages addressed to another system/component are ignored (0 = broadcast).
    """

    def __init__(
        self,
        store: MissionStore,
        *,
        clock: Callable[[], float],
        send: Callable[[Any, object], None],  # (a LinkId as given with the peer's message, message)
        on_changed: Callable[[], None],
        home: Callable[[], MissionItem],
        broadcast: Callable[[object], None] | None = None,
        on_current: Callable[[int], None] | None = None,
        system_id: int = 1,
        component_id: int = mavlink.MAV_COMP_ID_AUTOPILOT1,
        item_timeout_s: float = DEFAULT_ITEM_TIMEOUT_S,
        max_retries: int = DEFAULT_MAX_RETRIES,
        upload_timeout_s: float = DEFAULT_UPLOAD_TIMEOUT_S,
    ) -> None:
        if not item_timeout_s > 0:
            raise ValueError(f"item_timeout_s {item_timeout_s!r} must be > 0")
        if not (math.isfinite(upload_timeout_s) and upload_timeout_s > 0):
            raise ValueError(f"upload_timeout_s {upload_timeout_s!r} must be a finite number > 0")
        if max_retries < 0:
            raise ValueError(f"max_retries {max_retries!r} must be >= 0")
        self.store = store
        self._clock = clock
        self._send = send
        self._broadcast = broadcast if broadcast is not None else (lambda msg: send(ALL_LINKS, msg))
        self._on_changed = on_changed
        self._on_current = on_current or (lambda seq: None)
        self._home = home
        self.system_id = system_id
        self.component_id = component_id
        self.item_timeout_s = item_timeout_s
        self.max_retries = max_retries
        self.upload_timeout_s = upload_timeout_s
        self._upload: _Upload | None = None
        self._final_ack: _FinalAck | None = None
        self.last_upload_end: UploadEnd | None = None
        self._handlers = {
            "MISSION_COUNT": self._on_count,
            "MISSION_WRITE_PARTIAL_LIST": self._on_write_partial_list,
            "MISSION_ITEM_INT": self._on_item,
            "MISSION_ITEM": self._on_item,
            "MISSION_REQUEST_LIST": self._on_request_list,
            "MISSION_REQUEST_INT": self._on_request,
            "MISSION_REQUEST": self._on_request,
            "MISSION_CLEAR_ALL": self._on_clear_all,
            "MISSION_SET_CURRENT": self._on_set_current,
            "MISSION_ACK": self._on_ack,
        }

    # --- public API for the flight controller -----------------------------------------------------------------
    @property
    def upload_in_progress(self) -> bool:
        return self._upload is not None

    def handle(self, link_id: LinkId, msg) -> bool:
        """Process one received message; True if it was a mission-protocol message addressed to us."""
        handler = self._handlers.get(msg.get_type())
        if handler is None or not self._addressed_to_us(msg):
            return False
        handler(Peer.of(link_id, msg), msg)
        return True

    def tick(self) -> None:
        """Re-request a missing upload item after ``item_timeout_s`` of silence; give up after ``max_retries``, or
        once the uploader has been silent for ``upload_timeout_s``."""
        up = self._upload
        if up is None:
            return
        now = self._clock()
        silent = now - up.last_heard_s >= self.upload_timeout_s
        if not silent and now - up.last_request_s < self.item_timeout_s:
            return
        if silent or up.retries >= self.max_retries:
            log.warning("mission upload from %s timed out waiting for item %d (silent %.1f s)", up.peer,
                        up.requested_seq, now - up.last_heard_s)  # fmt: skip
            self._finish(up, UploadEnd.TIMED_OUT, mavlink.MAV_MISSION_OPERATION_CANCELLED)
            return
        up.retries += 1
        self._request(up, up.requested_seq)

    def set_current(self, seq: int) -> None:
        """The navigator moved to ``seq``: store it and tell every link (MISSION_CURRENT)."""
        self.store.set_current(seq)
        self._broadcast(self.current_message())

    def item_reached(self, seq: int) -> None:
        """The navigator reached item ``seq``: MISSION_ITEM_REACHED to every link."""
        self._broadcast(mavlink.MAVLink_mission_item_reached_message(seq))

    def current_message(self) -> mavlink.MAVLink_mission_current_message:
        """MISSION_CURRENT for the stored current item (also what periodic telemetry sends)."""
        return mavlink.MAVLink_mission_current_message(self.store.current_seq, self.store.download_count(MISSION))

    def download_item(self, mission_type: int, seq: int) -> MissionItem:
        """Item ``seq`` as a download returns it: home at MISSION seq 0, plain frames, ``current`` flag set."""
        if mission_type == MISSION and seq == 0:
            item = replace(self._home(), seq=0, mission_type=MISSION)
        else:
            item = self.store.items(mission_type)[seq]
        is_current = mission_type == MISSION and seq == self.store.current_seq
        return replace(item, frame=PLAIN_FRAME.get(item.frame, item.frame), current=int(is_current))

    # --- upload -------------------------------------------------------------------------------------------------
    def _on_count(self, peer: Peer, msg) -> None:
        mission_type = getattr(msg, "mission_type", MISSION)
        if not self._may_start(peer, mission_type):
            return
        if msg.count > self.store.max_items:
            self._ack(peer, mavlink.MAV_MISSION_NO_SPACE, mission_type)
            return
        if msg.count == 0:
            self.store.clear(mission_type)
            self._ack(peer, mavlink.MAV_MISSION_ACCEPTED, mission_type)
            self.last_upload_end = UploadEnd.ACCEPTED
            self._changed(mission_type)
            return
        self._start(_Upload(peer, mission_type, msg.count))

    def _on_write_partial_list(self, peer: Peer, msg) -> None:
        """MISSION_WRITE_PARTIAL_LIST: replace stored items start..end (inclusive). As ArduPilot: start must be a
        stored item and end may be one past the last (that item is appended; MAVProxy's ``wp changealt N`` sends
        end = N + 1); -1 as end means "to the last item"."""
        mission_type = getattr(msg, "mission_type", MISSION)
        if not self._may_start(peer, mission_type):
            return
        stored = self.store.download_count(mission_type)
        end = stored - 1 if msg.end_index == -1 else msg.end_index
        if not (0 <= msg.start_index <= end <= stored and msg.start_index < stored):
            log.info("partial write %d..%d from %s outside 0..%d", msg.start_index, msg.end_index, peer, stored - 1)
            self._ack(peer, mavlink.MAV_MISSION_ERROR, mission_type)
            return
        if end >= self.store.max_items:  # appending one past the end of a full list
            self._ack(peer, mavlink.MAV_MISSION_NO_SPACE, mission_type)
            return
        self._start(_Upload(peer, mission_type, end - msg.start_index + 1, first=msg.start_index, partial=True))

    def _may_start(self, peer: Peer, mission_type: int) -> bool:
        """Refuse a second uploader (DENIED) and unknown types (UNSUPPORTED); the same uploader starts over."""
        up = self._upload
        if up is not None and up.peer != peer:
            self._ack(peer, mavlink.MAV_MISSION_DENIED, mission_type)
            return False
        if up is not None:  # the same peer starts over (spec: a new COUNT restarts the transfer)
            self._upload = None
            self.last_upload_end = UploadEnd.SUPERSEDED
        if mission_type not in STORED_TYPES:
            self._ack(peer, mavlink.MAV_MISSION_UNSUPPORTED, mission_type)
            return False
        return True

    def _start(self, up: _Upload) -> None:
        up.last_heard_s = self._clock()
        self._final_ack = None
        self._upload = up
        self._request(up, up.first)

    def _on_item(self, peer: Peer, msg) -> None:
        up = self._upload
        mission_type = getattr(msg, "mission_type", MISSION)
        if up is None or mission_type != up.mission_type:
            self._repeat_final_ack(peer, mission_type, msg.seq)
            return
        if up.peer != peer:
            self._ack(peer, mavlink.MAV_MISSION_DENIED, mission_type)
            return
        up.last_heard_s = self._clock()
        if msg.get_type() == "MISSION_ITEM":
            up.use_int = False
        if msg.seq != up.requested_seq:
            # As ArduPilot (MissionItemProtocol::handle_mission_item): items are taken in order, only the one asked
            # for; any other (a duplicate, one ahead, one past the count) is answered INVALID_SEQUENCE and dropped,
            # and the upload goes on (the re-request timer is not reset: the next request comes on time).
            self._ack(peer, mavlink.MAV_MISSION_INVALID_SEQUENCE, mission_type)
            return
        item = MissionItem.from_message(msg)
        check = check_for_type(item, up.mission_type)
        if check.ok:
            check = self._check_jump(up, item)
        if not check.ok:
            log.info("mission item %d from %s rejected: %s: %s", msg.seq, peer, check.result_name, check.reason)
            self._send(peer.link_id, _statustext(mavlink.MAV_SEVERITY_WARNING, _refusal_text(item, check)))
            self._finish(up, UploadEnd.REJECTED, check.result)
            return
        up.received[msg.seq] = item
        missing = up.next_missing()
        if missing is None:
            items = [up.received[seq] for seq in up.seqs()]
            if up.partial:
                stored = list(self._stored_for_partial(up.mission_type))
                items = stored[: up.first] + items + stored[up.first + up.count :]
            problem = _whole_list_problem(up.mission_type, items)
            if problem is not None:  # each item was fine, together they are no fence (ArduPilot checks that too)
                log.info("fence list from %s rejected: %s", peer, problem)
                self._send(peer.link_id, _statustext(mavlink.MAV_SEVERITY_WARNING, f"Fence rejected: {problem}"))
                self._finish(up, UploadEnd.REJECTED, mavlink.MAV_MISSION_INVALID)
                return
            self.store.replace(up.mission_type, items, keep_current=up.partial)
            self._finish(up, UploadEnd.ACCEPTED, mavlink.MAV_MISSION_ACCEPTED)
            self._changed(up.mission_type)
        else:
            up.retries = 0
            self._request(up, missing)

    def _check_jump(self, up: _Upload, item: MissionItem) -> ItemCheck:
        """DO_JUMP must target an item of the mission being built, not home (ArduPilot answers MAV_MISSION_ERROR)."""
        if item.command != mavlink.MAV_CMD_DO_JUMP:
            return ItemCheck(mavlink.MAV_MISSION_ACCEPTED)
        size = up.first + up.count
        if up.partial:
            size = max(size, len(self._stored_for_partial(up.mission_type)))
        target = item.param1
        if not (math.isfinite(target) and target == int(target) and 1 <= target < size):
            text = f"item {item.seq} DO_JUMP: param1 target {target!r} is outside 1..{size - 1}"
            return ItemCheck(mavlink.MAV_MISSION_ERROR, "param1", text)
        return ItemCheck(mavlink.MAV_MISSION_ACCEPTED)

    def _stored_for_partial(self, mission_type: int) -> tuple[MissionItem, ...]:
        """The list a partial write edits: for MISSION an empty list still has its home slot (item 0)."""
        items = self.store.items(mission_type)
        if mission_type == MISSION and not items:
            return (replace(self._home(), seq=0, mission_type=MISSION),)
        return items

    def _on_ack(self, peer: Peer, msg) -> None:
        up = self._upload
        if up is not None and up.peer == peer and getattr(msg, "mission_type", MISSION) == up.mission_type:
            log.info("mission upload cancelled by %s: %s", peer, _result_name(msg.type))
            self._upload = None
            self.last_upload_end = UploadEnd.CANCELLED_BY_PEER
        # otherwise: the end of a download; nothing to do (the vehicle never waits for it)

    def _request(self, up: _Upload, seq: int) -> None:
        up.requested_seq = seq
        up.last_request_s = self._clock()
        cls = mavlink.MAVLink_mission_request_int_message if up.use_int else mavlink.MAVLink_mission_request_message
        self._send(up.peer.link_id, cls(up.peer.system, up.peer.component, seq, up.mission_type))

    def _finish(self, up: _Upload, end: UploadEnd, result: int) -> None:
        self._upload = None
        self.last_upload_end = end
        self._final_ack = _FinalAck(up.peer, up.mission_type, result, self._clock(), up.requested_seq)
        self._ack(up.peer, result, up.mission_type)

    def _repeat_final_ack(self, peer: Peer, mission_type: int, seq: int) -> None:
        """An item after the upload ended: if the uploader sends the item it ended on again soon, our final ACK was
        lost (the spec has the GCS resend its last item then), so repeat that ACK; anything else (e.g. an item an
        uploader sent ahead, past a refused one) is ignored."""
        last = self._final_ack
        window_s = self.item_timeout_s * (self.max_retries + 1)
        same = last is not None and (last.peer, last.mission_type, last.seq) == (peer, mission_type, seq)
        if last is not None and same and self._clock() - last.at_s <= window_s:
            self._ack(peer, last.result, mission_type)
            return
        log.debug("mission item %d from %s with no upload of type %d running: ignored", seq, peer, mission_type)

    # --- download -----------------------------------------------------------------------------------------------
    def _download_refused(self, peer: Peer, mission_type: int) -> bool:
        """ACK UNSUPPORTED and return True for a list type we do not keep.

        Unlike ArduPilot, a list that is being uploaded can still be read: the upload replaces it atomically at the
        end, so a reader meanwhile sees the old list whole (ArduPilot edits in place and so answers DENIED)."""
        if mission_type not in STORED_TYPES:
            self._ack(peer, mavlink.MAV_MISSION_UNSUPPORTED, mission_type)
            return True
        return False

    def _on_request_list(self, peer: Peer, msg) -> None:
        mission_type = getattr(msg, "mission_type", MISSION)
        if self._download_refused(peer, mission_type):
            return
        count = self.store.download_count(mission_type)
        self._send(
            peer.link_id, mavlink.MAVLink_mission_count_message(peer.system, peer.component, count, mission_type)
        )

    def _on_request(self, peer: Peer, msg) -> None:
        mission_type = getattr(msg, "mission_type", MISSION)
        if self._download_refused(peer, mission_type):
            return
        if not 0 <= msg.seq < self.store.download_count(mission_type):
            self._ack(peer, mavlink.MAV_MISSION_INVALID_SEQUENCE, mission_type)
            return
        item = self.download_item(mission_type, msg.seq)
        if msg.get_type() == "MISSION_REQUEST_INT":
            reply = item.to_int_message(peer.system, peer.component)
        else:
            reply = item.to_float_message(peer.system, peer.component)
        self._send(peer.link_id, reply)

    # --- clear / set current ------------------------------------------------------------------------------------
    def _on_clear_all(self, peer: Peer, msg) -> None:
        mission_type = getattr(msg, "mission_type", MISSION)
        up = self._upload
        if up is not None and up.peer != peer and mission_type in (up.mission_type, ALL_TYPES):
            self._ack(peer, mavlink.MAV_MISSION_DENIED, mission_type)
            return
        if mission_type not in (*STORED_TYPES, ALL_TYPES):
            self._ack(peer, mavlink.MAV_MISSION_UNSUPPORTED, mission_type)
            return
        if up is not None and mission_type in (up.mission_type, ALL_TYPES):
            self._upload = None
            self.last_upload_end = UploadEnd.CANCELLED_BY_PEER
        self.store.clear(mission_type)
        self._ack(peer, mavlink.MAV_MISSION_ACCEPTED, mission_type)
        self._changed(mission_type)

    def _on_set_current(self, peer: Peer, msg) -> None:
        count = self.store.download_count(MISSION)
        if not 0 <= msg.seq < count:
            text = f"Mission set current: seq {msg.seq} out of range 0..{count - 1}"
            self._send(peer.link_id, _statustext(mavlink.MAV_SEVERITY_WARNING, text))
            self._send(peer.link_id, self.current_message())  # spec: answer with the unchanged current item
            return
        self.store.set_current(msg.seq)
        self._broadcast(self.current_message())
        self._on_current(msg.seq)

    # --- helpers ------------------------------------------------------------------------------------------------
    def _changed(self, mission_type: int) -> None:
        self._on_changed()
        if mission_type in (MISSION, ALL_TYPES):
            self._broadcast(self.current_message())

    def _ack(self, peer: Peer, result: int, mission_type: int) -> None:
        self._send(peer.link_id, mavlink.MAVLink_mission_ack_message(peer.system, peer.component, result, mission_type))

    def _addressed_to_us(self, msg) -> bool:
        target_system = getattr(msg, "target_system", 0)
        target_component = getattr(msg, "target_component", 0)
        return target_system in (0, self.system_id) and target_component in (0, self.component_id)


def _whole_list_problem(mission_type: int, items: Sequence[MissionItem]) -> str | None:
    """Why a complete FENCE list is no fence (a polygon's vertex count, crossing edges), or None."""
    if mission_type != FENCE:
        return None
    try:
        fence_from_items(items)
    except FenceError as exc:
        return str(exc)
    return None


def _refusal_text(item: MissionItem, check: ItemCheck) -> str:
    """A STATUSTEXT-sized (50 characters) line naming the refused item and field, e.g. "Mission item 3 DO_JUMP:
    bad param2"; the full reason is in the log."""
    return f"Mission item {item.seq} {command_name(item.command)}: bad {check.field}"[:50]


def _statustext(severity: int, text: str) -> mavlink.MAVLink_statustext_message:
    return mavlink.MAVLink_statustext_message(severity, text.encode()[:50])


def _result_name(result: int) -> str:
    entry = mavlink.enums["MAV_MISSION_RESULT"].get(result)
    return entry.name if entry is not None else str(result)
