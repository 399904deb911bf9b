"""Mission upload, the client side, as a pure state machine: ``UploadTransfer`` (see ``gcs.mission_protocol``).

MISSION_COUNT -> the vehicle requests every item (MISSION_REQUEST_INT, or the deprecated MISSION_REQUEST, in any
order, repeated) -> MISSION_ITEM_INT (MISSION_ITEM when asked with MISSION_REQUEST) -> the vehicle's MISSION_ACK.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.errors import MissionError, MissionRejected, MissionTransferTimeout, mission_result_name
from gcs.mission_protocol import (
    DEFAULT_TIMEOUTS,
    KEEPS_PREVIOUS,
    MISSION,
    UNKNOWN_AFTER_ALL_SENT,
    MissionTimeouts,
    Transfer,
    TransferStatus,
    check_mission_type,
    type_matches,
)
from usvcore.mission import MissionItem, command_name

if TYPE_CHECKING:
    from gcs.connection import Message


#: most items an upload sends past the one requested
MAX_SEND_AHEAD = 8


class UploadTransfer(Transfer):
    """Client side of a mission upload; ``items`` are renumbered 0..n-1 in copies (the caller's stay untouched).

    ``send_ahead``: with each item requested, send up to that many of the following ones unasked. The spec's
    exchange is one round trip per item (0, the default); a vehicle that takes in-order items whether it asked
    for them or not -- ArduPilot: MissionItemProtocol::handle_mission_item checks only that the seq is the one it
    waits for, and answers any other with INVALID_SEQUENCE -- then takes ``send_ahead + 1`` items per round trip.
    A request for an item sent ahead moments ago is not answered again (it is on its way). Whatever
    ``send_ahead``, a resend brings the item after the last one requested too (see ``_resend``)."""

    def __init__(
        self,
        items: Sequence[MissionItem],
        *,
        target_system: int,
        target_component: int = 1,
        mission_type: int = MISSION,
        timeouts: MissionTimeouts = DEFAULT_TIMEOUTS,
        link_rtt_s: float | None = None,
        send_ahead: int = 0,
    ) -> None:
        if not isinstance(send_ahead, int) or isinstance(send_ahead, bool) or not 0 <= send_ahead <= MAX_SEND_AHEAD:
            raise ValueError(f"send_ahead must be an integer in 0..{MAX_SEND_AHEAD}, got {send_ahead!r}")
        super().__init__(target_system, target_component, timeouts, link_rtt_s)
        self.send_ahead = send_ahead
        self.mission_type = check_mission_type(mission_type)
        self.items: tuple[MissionItem, ...] = tuple(
            replace(item, seq=index, mission_type=mission_type) for index, item in enumerate(items)
        )
        self.sent: set[int] = set()  # items the vehicle asked for (and we answered)
        self.last_seq: int | None = None  # the item last requested (and sent)
        self.last_int = True  # the form the vehicle last asked for
        self.requests = 0
        self.repeated_requests = 0
        self.ignored_repeats = 0
        self.sent_ahead = 0  # items sent before the vehicle asked for them (with a resend, see _resend)
        self.invalid_sequence_acks = 0  # the vehicle's answers to an item it did not wait for (the upload goes on)
        self.restarts = 0
        self._restarted = False  # in the current exchange
        self.ack_result: int | None = None
        # when each item (None: MISSION_COUNT) last went out and how often: a request is timed against the send
        # that drew it, and only if that went out once (Karn's rule)
        self._sent_at: dict[int | None, float] = {}
        self._sends: dict[int | None, int] = {}

    @property
    def count(self) -> int:
        return len(self.items)

    @property
    def progress(self) -> tuple[int, int]:
        return len(self.sent), self.count

    def start(self, now: float) -> list[Message]:
        self._begin(now)
        return [self._count_message()]

    @property
    def all_on_wire(self) -> bool:
        """Every item went out at least once (asked for or ahead): the vehicle may hold the new mission."""
        return len([seq for seq in self._sends if seq is not None]) == self.count

    def on_message(self, msg: Message, now: float) -> list[Message]:
        if not self.running or not type_matches(msg, self.mission_type):
            return []
        kind = msg.get_type()
        if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            return self._on_request(msg.seq, kind == "MISSION_REQUEST_INT", now)
        if kind == "MISSION_ACK":
            self._on_ack(msg.type)
        return []

    def _on_request(self, seq: int, as_int: bool, now: float) -> list[Message]:
        if not 0 <= seq < self.count:
            return []  # a stray request (e.g. from an older, longer transfer): the vehicle will ask again
        self.requests += 1
        self.last_int = as_int
        if seq in self.sent:
            # A repeat: the vehicle missed our answer -- or the link duplicated a message and the vehicle asks
            # again for each copy. Answering every copy would let duplicates multiply (each extra answer is a
            # duplicate item that draws another request), so an item answered moments ago is not sent again;
            # if that answer was lost, the resend timer sends it.
            self.repeated_requests += 1
            # A repeat older than the newest request is a stale copy the link delayed: the vehicle asked for the
            # newer one after it, so it holds every item before that. The resend timer stays on the newest (sent
            # back to the old one, every resend would be an item the vehicle refuses as out of sequence).
            if self.last_seq is None or seq > self.last_seq:
                self.last_seq = seq
            if now - self._sent_at[seq] < self.timeouts.min_resend_s:
                self.ignored_repeats += 1
                return []
            self._sent(now)
            return [self._item(seq, now)]
        self.last_seq = seq
        # what drew this request: our item seq-1 (asked for, or sent ahead and so taken), else MISSION_COUNT
        trigger = seq - 1 if seq - 1 in self._sends else None
        if self._sends.get(trigger) == 1:
            self._sample_rtt(now - self._sent_at[trigger])
        if trigger is not None:
            self.sent.add(trigger)
        self.sent.add(seq)
        self._restarted = False
        self._progress(now, sample=False)
        # an item sent ahead moments ago, with the one this request acknowledges, is on its way: not sent again
        out = [] if self._in_flight(seq, now) else [self._item(seq, now)]
        return out + self._items_ahead(seq, self.send_ahead, now)

    def _in_flight(self, seq: int, now: float) -> bool:
        return seq in self._sends and now - self._sent_at[seq] < self._rto_s

    def _items_ahead(self, seq: int, n: int, now: float, *, again: bool = False) -> list[Message]:
        """Up to ``n`` items after ``seq`` that the vehicle has not asked for yet, unless one is on its way (or,
        ``again``: the resend timer ran out, nothing is on its way any more)."""
        out = []
        for ahead in range(seq + 1, min(self.count, seq + 1 + n)):
            if ahead not in self.sent and (again or not self._in_flight(ahead, now)):
                self.sent_ahead += 1
                out.append(self._item(ahead, now))
        return out

    def _item(self, seq: int, now: float) -> Message:
        """Item ``seq``, in the form the vehicle asks for, going out now."""
        self._sent_at[seq] = now
        self._sends[seq] = self._sends.get(seq, 0) + 1
        return self._item_message(seq)

    def _on_ack(self, result: int) -> None:
        if result == mavlink.MAV_MISSION_ACCEPTED:
            if not self.all_on_wire:
                return  # a stale ACK of an earlier transfer (duplicated or delayed by the link): not ours
            self.ack_result = result
            self._finish()
            return
        if result == mavlink.MAV_MISSION_INVALID_SEQUENCE and self.count:
            # ArduPilot's answer to an item other than the one it waits for (a duplicate, a resend that crossed its
            # request, an item sent ahead): dropped, and the upload goes on (MissionItemProtocol::handle_mission_item)
            self.invalid_sequence_acks += 1
            return
        self.ack_result = result
        name = mission_result_name(result)
        if self.last_seq is None:
            message = f"vehicle refused MISSION_COUNT {self.count}: {name}"
        else:
            item = self.items[self.last_seq]
            message = f"vehicle rejected item {self.last_seq} ({command_name(item.command)}): {name}"
        self._fail(MissionRejected(message, item_seq=self.last_seq, result=result, vehicle_state=KEEPS_PREVIOUS))

    def _give_up_s(self) -> float:
        all_sent = self.count and len(self.sent) == self.count
        return self._link_bound(self.timeouts.ack_s, 2) if all_sent else self._link_bound(self.timeouts.give_up_s)

    def _count_message(self) -> mavlink.MAVLink_mission_count_message:
        self._sent_at[None] = self._last_send_s
        self._sends[None] = self._sends.get(None, 0) + 1
        return mavlink.MAVLink_mission_count_message(
            self.target_system, self.target_component, self.count, self.mission_type
        )

    def _item_message(self, seq: int) -> Message:
        item = self.items[seq]
        if self.last_int:
            return item.to_int_message(self.target_system, self.target_component)
        return item.to_float_message(self.target_system, self.target_component)

    def _resend(self) -> list[Message]:
        """MISSION_COUNT until the first request; then the last item requested and the one after it.

        The next request is overdue: either our item was lost, or the vehicle's request for the next one. The
        vehicle takes items in order (ArduPilot answers any other with INVALID_SEQUENCE and goes on), so sending
        both recovers from either loss in one round trip, where the vehicle's own re-request comes a second later.

        A vehicle that stays silent for half the give-up time mid-upload may have dropped the upload (some end it
        on any MISSION_ACK from the uploader, and a late, reordered ACK of an earlier download is one): MISSION_COUNT
        is sent once more, which by the spec restarts the transfer, and the restart counts as progress.
        """
        if self.last_seq is None:
            return [self._count_message()]
        stalled = self._last_send_s - self._exchange_started_s >= self._give_up_s() / 2
        if stalled and not self._restarted and len(self.sent) < self.count:
            self._restarted = True
            self.restarts += 1
            # the vehicle starts over: its requests are new again (as repeats they would not count as progress)
            self.sent.clear()
            self._sends.clear()
            self._exchange_started_s = self._last_send_s
            self._give_up_at = self._last_send_s + self._give_up_s()
            self._sent(self._last_send_s)
            return [self._count_message()]
        now = self._last_send_s
        ahead = self._items_ahead(self.last_seq, max(1, self.send_ahead), now, again=True)
        return [self._item(self.last_seq, now), *ahead]

    def _timeout_error(self, now: float) -> MissionError:
        waited = self._waited(now)
        if self.last_seq is None:
            return MissionTransferTimeout(
                f"no MISSION_REQUEST for MISSION_COUNT {self.count} after {waited}", vehicle_state=KEEPS_PREVIOUS
            )
        if self.all_on_wire:
            return MissionTransferTimeout(
                f"no MISSION_ACK after all {self.count} items were sent ({waited})",
                item_seq=self.last_seq,
                vehicle_state=UNKNOWN_AFTER_ALL_SENT,
            )
        return MissionTransferTimeout(
            f"vehicle stopped requesting items after item {self.last_seq} "
            f"({len(self.sent)} of {self.count} sent{' since MISSION_COUNT was sent again' if self.restarts else ''}; "
            f"{waited})",
            item_seq=self.last_seq,
            vehicle_state=KEEPS_PREVIOUS,
        )

    def _cancel_state(self) -> str:
        return UNKNOWN_AFTER_ALL_SENT if self.count and self.all_on_wire else KEEPS_PREVIOUS

    def _on_give_up(self) -> list[Message]:
        """Best effort: tell the vehicle we stopped, so if the link comes back it does not wait for us (and
        refuse other uploaders) until its own timeout."""
        return [self._ack(mavlink.MAV_MISSION_OPERATION_CANCELLED)]

    @property
    def ack_missing_only(self) -> bool:
        """Failed only because the final ACK never came (the vehicle may well hold the new mission)."""
        return (
            self.status is TransferStatus.FAILED
            and isinstance(self.error, MissionTransferTimeout)
            and self.all_on_wire
            and self.ack_result is None
        )


__all__ = ["MAX_SEND_AHEAD", "UploadTransfer"]
