"""Mission download, the client side, as a pure state machine: ``DownloadTransfer`` (see ``gcs.mission_protocol``).

MISSION_REQUEST_LIST -> MISSION_COUNT -> MISSION_REQUEST_INT for the lowest missing seqs (one at a time, or a
window of them), re-requested on timeout -> MISSION_ACK ACCEPTED; the result is a ``DownloadResult``.

A vehicle may serve a download as a session with its own timeout and drop it, after which it ignores every
MISSION_REQUEST_INT: MAVSDK's MissionRawServer (MavlinkMissionTransferServer::SendOutgoingMission) ends it after
about 2 s without a request, or after an item was sent 5 times; PX4 (MavlinkMissionManager) after its protocol
timeout. A client starved of CPU, or a bad link, then re-requests an item that can never come. So when no item has
arrived for ``RESTART_AFTER`` of the give-up time, the download sends MISSION_REQUEST_LIST again (a new session),
at most ``MAX_RESTARTS`` times. ArduPilot answers any request without a session (see
docs/design/ardupilot.md#what-mavsdk-and-mavproxy-expect-of-a-vehicle).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.errors import MissionError, MissionRejected, MissionTransferTimeout, mission_result_name
from gcs.mission_protocol import (
    DEFAULT_TIMEOUTS,
    MISSION,
    UNCHANGED,
    MissionTimeouts,
    Transfer,
    check_mission_type,
    type_matches,
)
from usvcore.mission import MissionItem

if TYPE_CHECKING:
    from gcs.connection import Message


@dataclass(frozen=True)
class DownloadResult:
    """Items read from the vehicle (seq order) and whether they came in the MISSION_ITEM_INT form."""

    items: tuple[MissionItem, ...]
    int_form: bool


class DownloadTransfer(Transfer):
    """Client side of a mission download.

    ``window`` is how many item requests may be outstanding at once. 1 is the spec's one-at-a-time exchange;
    more lets the losses of a bad link overlap instead of adding up (vehicles answer each MISSION_REQUEST_INT on
    its own: ArduPilot, the simulator and MAVSDK do), always asking for the lowest missing items.
    """

    #: unanswered MISSION_REQUEST_INT for the first item before also trying the deprecated MISSION_REQUEST. Both
    #: forms are then asked for until the vehicle answers: a lossy link loses two requests in a row often (one
    #: time in eight at 20 % loss each way), and switching to MISSION_REQUEST alone would bring every coordinate of
    #: a vehicle that speaks MISSION_ITEM_INT back in float32 (about 1 cm off)
    INT_FALLBACK_AFTER = 2
    #: what refuses a download already under way (ArduPilot: another ground station started an upload)
    REFUSALS = frozenset({mavlink.MAV_MISSION_DENIED, mavlink.MAV_MISSION_UNSUPPORTED})
    #: requests in flight before the link's rate is known (at most ``window``)
    FIRST_WINDOW = 4
    #: items whose arrival times give the rate (items/s) the link delivers
    RATE_ITEMS = 8
    #: the window is this many times what the link delivers in its shortest round trip, plus two: enough to keep
    #: it busy, not so many that the requests' answers queue in a radio buffer (and overflow it)
    WINDOW_HEADROOM = 1.5
    #: fraction of the give-up time an item may stay unanswered before MISSION_REQUEST_LIST is sent again (the
    #: vehicle may have dropped its session); the give-up time still runs from the last item
    RESTART_AFTER = 1.0 / 3.0
    #: MISSION_REQUEST_LIST sent again at most this many times per download; then it fails as before
    MAX_RESTARTS = 2

    def __init__(
        self,
        *,
        target_system: int,
        target_component: int = 1,
        mission_type: int = MISSION,
        timeouts: MissionTimeouts = DEFAULT_TIMEOUTS,
        window: int = 1,
        link_rtt_s: float | None = None,
        any_order: bool = False,
    ) -> None:
        """``any_order``: the vehicle answers a request for any item at any time, with or without a session
        (ArduPilot: MissionItemProtocol::handle_mission_request_int serves any seq below its count): after a
        restart with the same count the items received are kept and the download resumes at the lowest missing one.
        Otherwise (MAVSDK, PX4) a new session serves items in order from 0 only -- MAVSDK ignores a request above its
        next seq, PX4 aborts with MAV_MISSION_ERROR -- so a restart asks for every item again, from 0."""
        if not isinstance(window, int) or isinstance(window, bool) or not 1 <= window <= 64:
            raise ValueError(f"window must be an integer in 1..64, got {window!r}")
        super().__init__(target_system, target_component, timeouts, link_rtt_s)
        self.mission_type = check_mission_type(mission_type)
        self.max_window = window
        self.window = min(window, self.FIRST_WINDOW)  # grows to what the link carries in a round trip (_pace)
        self._arrivals: list[float] = []  # when the last items came (the rate the link delivers them at)
        self._armed_rto_s = self._rto_s  # the interval the resend timer was last armed with
        self.count: int | None = None
        self.received: dict[int, MissionItem] = {}
        self.float_seqs: set[int] = set()  # items that came as MISSION_ITEM (float32 coordinates)
        self.use_int = True
        self.both_forms = False  # asking in both forms (the INT form went unanswered at first)
        self._speaks_int = False  # a MISSION_ITEM_INT came: the vehicle speaks it
        # items asked for in both forms: once the vehicle spoke INT, their float answers are to our float requests
        # (a float answer to an INT request is the vehicle's own choice, and kept)
        self._float_asked: set[int] = set()
        self.outstanding: set[int] = set()  # requested, not yet received
        # when each item was (last) requested, and those requested more than once: with a window of requests in
        # flight each answer is timed against its own request, and only if it was sent once (Karn's rule)
        self._requested_at: dict[int, float] = {}
        self._requested_again: set[int] = set()
        self._next_new = 0  # lowest seq never requested
        self.duplicates = 0
        self.stale_acks = 0
        self.any_order = any_order
        self.restarts = 0  # MISSION_REQUEST_LIST sent again mid-download
        self._restarting = False  # waiting for the MISSION_COUNT of a restart
        self.result: DownloadResult | None = None

    @property
    def progress(self) -> tuple[int, int]:
        return len(self.received), self.count or 0

    def start(self, now: float) -> list[Message]:
        self._begin(now)
        return [self._request_list()]

    def _request_list(self) -> mavlink.MAVLink_mission_request_list_message:
        return mavlink.MAVLink_mission_request_list_message(
            self.target_system, self.target_component, self.mission_type
        )

    def _request(self, seq: int) -> list[Message]:
        """The request(s) for ``seq``, sent now (``_last_send_s``: every caller restarted the resend timer first)."""
        self.outstanding.add(seq)
        if seq in self._requested_at:
            self._requested_again.add(seq)
        self._requested_at[seq] = self._last_send_s
        forms = [mavlink.MAVLink_mission_request_int_message, mavlink.MAVLink_mission_request_message]
        if not self.both_forms:
            forms = forms[:1] if self.use_int else forms[1:]
        else:
            self._float_asked.add(seq)
        return [cls(self.target_system, self.target_component, seq, self.mission_type) for cls in forms]

    @property
    def first_missing(self) -> int | None:
        return min(self.outstanding) if self.outstanding else None

    def on_message(self, msg: Message, now: float) -> list[Message]:
        if not self.running or not type_matches(msg, self.mission_type):
            return []
        kind = msg.get_type()
        if kind == "MISSION_COUNT":
            if self._restarting:
                self._restarted(msg.count)
            elif self.count is not None:
                return []  # a duplicate (or the answer to a resent REQUEST_LIST)
            self.count = msg.count
            self._progress(now)
            out = self._next()
            self._arm()
            return out
        if kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            return self._on_item(msg, now)
        if kind == "MISSION_ACK" and msg.type == mavlink.MAV_MISSION_INVALID_SEQUENCE:
            # We only ever request seqs below the count: this answers a late request of an earlier download of a
            # longer list (duplicated or delayed by the link), not ours.
            self.stale_acks += 1
        elif kind == "MISSION_ACK" and self.count is not None and msg.type not in self.REFUSALS:
            # The vehicle has answered MISSION_REQUEST_LIST: an item-level result now answers something else (a
            # late ACK of an upload that ended, e.g. to an item sent after a refused one), not our requests.
            self.stale_acks += 1
        elif kind == "MISSION_ACK" and msg.type != mavlink.MAV_MISSION_ACCEPTED:
            name = mission_result_name(msg.type)
            self._fail(MissionRejected(f"vehicle refused the download: {name}", result=msg.type,
                                       item_seq=self.first_missing, vehicle_state=UNCHANGED))  # fmt: skip
        return []

    def _restart_after_s(self) -> float:
        return self.RESTART_AFTER * self._give_up_s()

    def _restarted(self, count: int) -> None:
        """The MISSION_COUNT of a restart: resume (same count, a vehicle that answers any item) or start over."""
        self._restarting = False
        self.outstanding.clear()
        self._requested_again.update(self._requested_at)  # answers to old requests give no round trip (Karn)
        self._next_new = 0
        if count == self.count and self.any_order:
            return  # the items received are kept: _next asks for the missing ones
        # a new count means a new mission; a session-bound vehicle serves items from 0 in order only
        self.received.clear()
        self.float_seqs.clear()
        self._float_asked.clear()

    def _on_item(self, msg: Message, now: float) -> list[Message]:
        if self.count is None or self._restarting or not 0 <= msg.seq < self.count:
            return []
        as_int = msg.get_type() == "MISSION_ITEM_INT"
        again: list[Message] = []
        if as_int and not self._speaks_int:  # INT from now on; what came as float is asked for again in INT
            self._speaks_int, self.both_forms, self.use_int = True, False, True
            for seq in self.float_seqs - {msg.seq}:
                del self.received[seq]
                again += self._request(seq)
            self.received.pop(msg.seq, None)
            self.float_seqs.clear()
        elif not as_int:
            if self._speaks_int and msg.seq in self._float_asked:
                return []  # the float answer to our float request: the INT one answers it better, wait for that
            if not self.both_forms:
                self.use_int = False  # it answers MISSION_REQUEST_INT with MISSION_ITEM: ask in its form
        if msg.seq in self.received:
            self.duplicates += 1
            return again
        self.received[msg.seq] = MissionItem.from_message(msg)
        self.outstanding.discard(msg.seq)
        if not as_int:
            self.float_seqs.add(msg.seq)
        sent = self._requested_at.get(msg.seq)
        if sent is not None and msg.seq not in self._requested_again:
            self._sample_rtt(now - sent)
        self._pace(now)
        self._progress(now, sample=False)
        out = again + self._next()  # an unrequested (out-of-order) item just frees no window slot
        self._arm()
        return out

    def _pace(self, now: float) -> None:
        """Fit the window to the link: what it delivers per second (the last items' arrivals) times its shortest
        round trip, with headroom; never more than ``max_window``. A window that is too small leaves the link idle
        (one round trip per window), one too large only fills the vehicle's radio buffer."""
        self._arrivals = [*self._arrivals[-(self.RATE_ITEMS - 1):], now]
        span = self._arrivals[-1] - self._arrivals[0]
        if len(self._arrivals) < self.RATE_ITEMS or span <= 0 or self.min_rtt_s is None:
            return
        rate = (len(self._arrivals) - 1) / span
        fitted = math.ceil(self.WINDOW_HEADROOM * rate * self.min_rtt_s) + 2
        self.window = max(1, min(self.max_window, fitted))

    def _arm(self) -> None:
        """The resend timer runs from the oldest outstanding request: each request is resent once its own round
        trip is overdue, not held back while the answers to later ones keep coming."""
        if self.running and self.outstanding:
            oldest = min(self._requested_at[seq] for seq in self.outstanding)
            self._armed_rto_s = self._rto_s
            self.deadline = min(oldest + self._rto_s, self._give_up_at)

    def _next(self) -> list[Message]:
        """Finish when every item is here; else top the window up with the lowest items never requested."""
        assert self.count is not None
        if len(self.received) == self.count:
            items = tuple(self.received[seq] for seq in range(self.count))
            self.result = DownloadResult(items=items, int_form=not self.float_seqs)
            self._finish()
            return [self._ack(mavlink.MAV_MISSION_ACCEPTED)]
        requests = []
        while len(self.outstanding) < self.window and self._next_new < self.count:
            if self._next_new not in self.received:
                requests += self._request(self._next_new)
            self._next_new += 1
        return requests

    def _resend(self) -> list[Message]:
        """Ask again for the outstanding items whose round trip is overdue (the timer was armed for the oldest)."""
        if self.count is None or self._restarting:
            return [self._request_list()]
        now = self._last_send_s
        if self.restarts < self.MAX_RESTARTS and now - self._exchange_started_s >= self._restart_after_s():
            return self._restart()
        if not self.received and self.use_int and not self.both_forms and self.tries >= self.INT_FALLBACK_AFTER:
            self.both_forms = True  # maybe the vehicle does not speak MISSION_REQUEST_INT
        due = [seq for seq in sorted(self.outstanding) if now - self._requested_at[seq] >= self._armed_rto_s - 1e-6]
        out = [request for seq in due or sorted(self.outstanding)[:1] for request in self._request(seq)]
        self._arm()
        return out

    def _restart(self) -> list[Message]:
        """MISSION_REQUEST_LIST again: the vehicle may have dropped its session. Items are ignored until its
        MISSION_COUNT (``_restarted``), which is progress; the give-up time still runs from the last progress, so a
        vehicle that stays silent fails as soon as without restarts."""
        self.restarts += 1
        self._restarting = True
        return [self._request_list()]

    def _timeout_error(self, now: float) -> MissionError:
        if self.count is None or not self.outstanding:
            return MissionTransferTimeout(
                f"no MISSION_COUNT after {self._waited(now)} of MISSION_REQUEST_LIST", vehicle_state=UNCHANGED
            )
        times = "once" if self.restarts == 1 else f"{self.restarts} times"
        again = f"; MISSION_REQUEST_LIST sent again {times}" if self.restarts else ""
        return MissionTransferTimeout(
            f"item {self.first_missing} never arrived after {self._waited(now)} of its request "
            f"({len(self.received)} of {self.count} received{again})",
            item_seq=self.first_missing,
            vehicle_state=UNCHANGED,
        )


__all__ = ["DownloadResult", "DownloadTransfer"]
