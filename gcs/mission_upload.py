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


class UploadTransfer(Transfer):
    """Client side of a mission upload; ``items`` are renumbered 0..n-1 in copies (the caller's stay untouched)."""

    def __init__(
        self,
        items: Sequence[MissionItem],
        *,
        target_system: int,
        target_component: int = 1,
        mission_type: int = MISSION,
        timeouts: MissionTimeouts = DEFAULT_TIMEOUTS,
    ) -> None:
        super().__init__(target_system, target_component, timeouts)
        self.mission_type = check_mission_type(mission_type)
        self.items: tuple[MissionItem, ...] = tuple(
            replace(item, seq=index, mission_type=mission_type) for index, item in enumerate(items)
        )
        self.sent: set[int] = set()
        self.last_seq: int | None = None  # the item last requested (and sent)
        self.last_int = True  # the form the vehicle last asked for
        self.requests = 0
        self.repeated_requests = 0
        self.ignored_repeats = 0
        self.restarts = 0
        self._restarted = False  # in the current exchange
        self.ack_result: int | None = None
        self._answered_at: dict[int, float] = {}

    @property
    def count(self) -> int:
        return len(self.items)

    @property
    def progress(self) -> tuple[int, int]:
        return len(self.sent), self.count

    def start(self, now: float) -> list[Message]:
        self._begin(now)
        return [self._count_message()]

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
        self.last_seq = seq
        if seq in self.sent:
            # A repeat: the vehicle missed our answer -- or the link duplicated a message and the vehicle asks
            # again for each copy. Answering every copy would let duplicates multiply (each extra answer is a
            # duplicate item that draws another request), so an item answered moments ago is not sent again;
            # if that answer was lost, the resend timer sends it.
            self.repeated_requests += 1
            if now - self._answered_at[seq] < self.timeouts.min_resend_s:
                self.ignored_repeats += 1
                return []
            self._sent(now)
        else:
            self.sent.add(seq)
            self._restarted = False
            self._progress(now)
        self._answered_at[seq] = now
        return [self._item_message(seq)]

    def _on_ack(self, result: int) -> None:
        if result == mavlink.MAV_MISSION_ACCEPTED:
            if len(self.sent) < self.count:
                return  # a stale ACK of an earlier transfer (duplicated or delayed by the link): not ours
            self.ack_result = result
            self._finish()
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
        return self.timeouts.ack_s if all_sent else self.timeouts.give_up_s

    def _count_message(self) -> mavlink.MAVLink_mission_count_message:
        return mavlink.MAVLink_mission_count_message(
            self.target_system, self.target_component, self.count, self.mission_type
        )

    def _item_message(self, seq: int) -> Message:
        item = self.items[seq]
        if self.last_int:
            return item.to_int_message(self.target_system, self.target_component)
        return item.to_float_message(self.target_system, self.target_component)

    def _resend(self) -> list[Message]:
        """MISSION_COUNT until the first request; then the last item, which makes the vehicle repeat its request
        (or its ACK) if that was what got lost.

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
            self._exchange_started_s = self._last_send_s
            self._give_up_at = self._last_send_s + self._give_up_s()
            self._sent(self._last_send_s)
            return [self._count_message()]
        self._answered_at[self.last_seq] = self._last_send_s
        return [self._item_message(self.last_seq)]

    def _timeout_error(self, now: float) -> MissionError:
        waited = self._waited(now)
        if self.last_seq is None:
            return MissionTransferTimeout(
                f"no MISSION_REQUEST for MISSION_COUNT {self.count} after {waited}", vehicle_state=KEEPS_PREVIOUS
            )
        if len(self.sent) == self.count:
            return MissionTransferTimeout(
                f"no MISSION_ACK after all {self.count} items were sent ({waited})",
                item_seq=self.last_seq,
                vehicle_state=UNKNOWN_AFTER_ALL_SENT,
            )
        return MissionTransferTimeout(
            f"vehicle stopped requesting items after item {self.last_seq} "
            f"({len(self.sent)} of {self.count} sent; {waited})",
            item_seq=self.last_seq,
            vehicle_state=KEEPS_PREVIOUS,
        )

    def _cancel_state(self) -> str:
        return UNKNOWN_AFTER_ALL_SENT if self.count and len(self.sent) == self.count else KEEPS_PREVIOUS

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
            and len(self.sent) == self.count
            and self.ack_result is None
        )


__all__ = ["UploadTransfer"]
