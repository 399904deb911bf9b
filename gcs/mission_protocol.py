"""The client side of the MAVLink mission protocol as pure state machines: upload, download, clear, set current.

Implements the ground-station side of the MAVLink mission protocol (mavlink.io/en/services/mission.html):

- Upload: MISSION_COUNT -> the vehicle requests every item (MISSION_REQUEST_INT, or the deprecated
  MISSION_REQUEST, in any order, repeated) -> MISSION_ITEM_INT (MISSION_ITEM when asked with MISSION_REQUEST)
  -> the vehicle's MISSION_ACK. MISSION_COUNT is resent while no request comes back; the last item is resent when
  the vehicle goes quiet, and MISSION_COUNT once more (a restart) if it stays quiet for half the give-up time; a
  repeat request arriving moments after our answer (a link duplicate) is not answered twice, which would snowball;
  an error ACK names the item last requested and the MAV_MISSION_RESULT. The protocol has no transfer id, so a late
  item of an earlier upload could pass for one of this upload: the verifying download is what catches that.
- Download: MISSION_REQUEST_LIST -> MISSION_COUNT -> MISSION_REQUEST_INT for the lowest missing seqs (one at a
  time as the spec has it, or a small window of them so that losses overlap), re-requested on timeout;
  out-of-order and duplicate items are accepted; MISSION_ACK ACCEPTED ends it. A vehicle that answers with
  MISSION_ITEM (or not at all to the INT form) is asked with MISSION_REQUEST.
- Clear: MISSION_CLEAR_ALL until a MISSION_ACK (the client then reads back). Set current: MISSION_SET_CURRENT until
  MISSION_CURRENT shows it (refused at once if MISSION_CURRENT.total says the item does not exist).

The protocol logic lives in pure state machines (``UploadTransfer``, ``DownloadTransfer``, ``ClearTransfer``,
``SetCurrentTransfer``): ``start(now)``, ``on_message(msg, now)``, ``on_tick(now)`` and ``cancel(now)`` each return
the messages to send, and ``status`` / ``error`` / ``result`` say how it ended. They do no I/O and read no clock,
so they are tested with a fake clock and a list as sender. ``gcs.mission_transfer.MissionClient`` drives them over
a ``gcs.connection.Connection``.

Timing (``MissionTimeouts``): an exchange fails after the spec's 1.5 s x (5 retries + 1) without progress, but
resends as soon as a retransmission timeout measured on this link expires (RFC 6298 style, backed off on loss),
so a 20 %-loss link costs little time and a dead link fails in bounded time. The final MISSION_ACK gets its own
wait (``ack_s``).

What the vehicle holds after a failure is always stated (``MissionError.vehicle_state``): a vehicle replaces its
mission only when an upload completes, so a failed or cancelled upload without an ACK leaves the previous mission
in place -- except when every item was sent and only the ACK is missing, where the outcome is unknown until a
download (``MissionClient.upload(verify=True)`` does that download and settles it, with
``gcs.mission_compare``).
"""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.errors import (  # MissionCancelled, MissionVerifyFailed: importable from here as before
    MissionCancelled,
    MissionError,
    MissionRejected,
    MissionTransferTimeout,
    MissionVerifyFailed,
    mission_result_name,
)
from usvcore.mission import MissionItem, command_name

if TYPE_CHECKING:
    from gcs.connection import Message

MISSION = mavlink.MAV_MISSION_TYPE_MISSION
FENCE = mavlink.MAV_MISSION_TYPE_FENCE
RALLY = mavlink.MAV_MISSION_TYPE_RALLY

#: what the vehicle holds after a failure, in the words ``MissionError.vehicle_state`` uses
KEEPS_PREVIOUS = "the vehicle keeps its previous mission"
UNKNOWN_AFTER_ALL_SENT = (
    "every item was sent but the vehicle's MISSION_ACK never arrived: it may hold the new mission or its previous "
    "one (download to check)"
)
UNCHANGED = "the vehicle's mission is unchanged"
CLEAR_UNKNOWN = "the vehicle did not confirm the clear: its mission may or may not be cleared (download to check)"
DIFFERS = "the vehicle holds a mission that differs from the one sent"
CURRENT_UNCHANGED = "the vehicle's current item is unchanged"

#: resend-interval growth per unanswered resend. Gentler than TCP's 2: on a lossy radio with 20 % loss each way a
#: resend fails 36 % of the time, and doubling makes the expected wait per loss more than twice the base interval.
BACKOFF = 1.5
# The resend timer never falls below this many times the shortest round trip seen in the transfer: that is what
# the link itself takes (latency + one frame each way), so a run of quick samples cannot drive it under the link.
LINK_FLOOR_FACTOR = 1.5


@dataclass(frozen=True)
class MissionTimeouts:
    """Protocol timing. The spec's defaults (1.5 s per exchange, 5 retries) bound how long a transfer waits.

    A transfer gives up after ``item_s * (retries + 1)`` seconds without progress -- as long as the spec's
    ``retries`` resends ``item_s`` apart would take -- but resends sooner when the link is fast: the resend
    interval is a retransmission timeout measured from the round trips of this transfer (RFC 6298 style: smoothed
    RTT + 4 x its variation, backed off x1.5 on each loss, within ``min_resend_s``..``max_resend_s``). On a 20 %-loss
    link that is many more attempts within the same bound, so long missions still get through, and a dead link
    still fails in bounded time.

    Parameters
    ----------
    item_s : float
        The spec's per-exchange timeout (s); ``item_s * (retries + 1)`` is the wait without progress.
    ack_s : float
        How long to wait (s) for the final MISSION_ACK once every item of an upload was sent.
    retries : int
        The spec's retry count.
    min_resend_s, max_resend_s : float
        Bounds of the adaptive resend interval (s); the first resend, before any round trip was measured, waits
        ``max_resend_s``.
    total_s : float
        Overall bound on one transfer (s), however the vehicle keeps it going (e.g. a vehicle that announces
        65,535 items and answers every request): it then fails with MissionTransferTimeout.
    """

    item_s: float = 1.5
    ack_s: float = 3.0
    retries: int = 5
    min_resend_s: float = 0.01
    max_resend_s: float = 0.5
    total_s: float = 300.0

    def __post_init__(self) -> None:
        for name in ("item_s", "ack_s", "min_resend_s", "max_resend_s", "total_s"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ValueError(f"MissionTimeouts.{name} must be a positive number of seconds, got {value!r}")
        if not isinstance(self.retries, int) or isinstance(self.retries, bool) or self.retries < 0:
            raise ValueError(f"MissionTimeouts.retries must be an integer >= 0, got {self.retries!r}")
        if self.min_resend_s > self.max_resend_s:
            raise ValueError(
                f"MissionTimeouts.min_resend_s {self.min_resend_s!r} must not exceed max_resend_s {self.max_resend_s!r}"
            )

    @property
    def give_up_s(self) -> float:
        """Seconds without progress after which an exchange fails."""
        return self.item_s * (self.retries + 1)


DEFAULT_TIMEOUTS = MissionTimeouts()


class TransferStatus(enum.Enum):
    RUNNING = "running"
    DONE = "done"
    FAILED = "failed"
    CANCELLED = "cancelled"


def _check_mission_type(mission_type: int) -> int:
    if mission_type not in (MISSION, FENCE, RALLY):
        raise ValueError(f"mission_type must be MAV_MISSION_TYPE_MISSION, _FENCE or _RALLY, got {mission_type!r}")
    return mission_type


def _type_matches(msg: Message, mission_type: int) -> bool:
    return getattr(msg, "mission_type", MISSION) == mission_type


class Transfer:
    """Shared bookkeeping: status, the resend timer (adaptive) and the give-up time of the current exchange.

    ``deadline`` is when ``on_tick`` next has something to do (resend or give up); a driver sleeps until then or
    until a message arrives.
    """

    def __init__(self, target_system: int, target_component: int, timeouts: MissionTimeouts) -> None:
        self.target_system = target_system
        self.target_component = target_component
        self.timeouts = timeouts
        self.status = TransferStatus.RUNNING
        self.error: MissionError | None = None
        self.deadline: float | None = None
        self.tries = 0  # resends since the last progress (sends of the current exchange = tries + 1)
        self.resends = 0  # resends after a timeout, over the whole transfer
        self.srtt_s: float | None = None  # smoothed round-trip time of this transfer
        self._rttvar_s = 0.0
        self.min_rtt_s: float | None = None  # shortest round trip of this transfer: the link's floor
        self._rto_s = timeouts.max_resend_s
        self._last_send_s = 0.0
        self._give_up_at = 0.0
        self._exchange_started_s = 0.0
        self._transfer_started_s: float | None = None

    @property
    def running(self) -> bool:
        return self.status is TransferStatus.RUNNING

    def start(self, now: float) -> list[Message]:
        """Begin the exchange; the messages to send first (by default the one ``_resend`` repeats)."""
        self._begin(now)
        return self._resend()

    def on_message(self, msg: Message, now: float) -> list[Message]:
        raise NotImplementedError

    def on_tick(self, now: float) -> list[Message]:
        """Resend when the resend timer expires; fail once the exchange made no progress for too long, or the
        whole transfer has taken ``timeouts.total_s``."""
        if not self.running:
            return []
        if self._transfer_started_s is not None and now - self._transfer_started_s >= self.timeouts.total_s:
            done, total = getattr(self, "progress", (0, 0))
            self._fail(MissionTransferTimeout(
                f"transfer not finished after {now - self._transfer_started_s:.1f} s, the overall bound (total_s): "
                f"{done} of {total} items done", vehicle_state=self._cancel_state(),
            ))  # fmt: skip
            return self.cancel_messages()
        if self.deadline is None or now < self.deadline:
            return []
        if now >= self._give_up_at:
            self._fail(self._timeout_error(now))
            return self._on_give_up()
        self.tries += 1
        self.resends += 1
        self._rto_s = min(self._rto_s * BACKOFF, self.timeouts.max_resend_s)  # back off while nothing comes back
        self._sent(now)
        return self._resend()

    def cancel(self, now: float) -> list[Message]:
        """Stop the transfer; returns MISSION_ACK OPERATION_CANCELLED when the vehicle is mid-transfer."""
        if not self.running:
            return []
        self.status = TransferStatus.CANCELLED
        self.error = MissionCancelled("transfer cancelled by the caller", vehicle_state=self._cancel_state())
        return self.cancel_messages()

    def cancel_messages(self) -> list[Message]:
        """What tells the vehicle this transfer is over (MISSION_ACK OPERATION_CANCELLED)."""
        return [self._ack(mavlink.MAV_MISSION_OPERATION_CANCELLED)]

    # --- hooks ----------------------------------------------------------------------------------------------
    def _resend(self) -> list[Message]:
        raise NotImplementedError

    def _timeout_error(self, now: float) -> MissionError:
        raise NotImplementedError

    def _cancel_state(self) -> str:
        return UNCHANGED

    def _on_give_up(self) -> list[Message]:
        """Messages to send once the transfer timed out (none by default)."""
        return []

    def _give_up_s(self) -> float:
        return self.timeouts.give_up_s

    # --- timer helpers --------------------------------------------------------------------------------------
    def _begin(self, now: float) -> None:
        """The first message of the transfer was sent."""
        if self._transfer_started_s is None:
            self._transfer_started_s = now
        self.tries = 0
        self._exchange_started_s = now
        self._give_up_at = now + self._give_up_s()
        self._sent(now)

    def _progress(self, now: float, sample: bool = True) -> None:
        """The vehicle moved the transfer on: sample the round trip (only if nothing was resent: Karn's rule),
        restart the give-up time and the resend timer. ``sample=False``: the caller sampled it (or could not) itself,
        against the request the answer belongs to."""
        if sample and self.tries == 0:
            self._sample_rtt(now - self._last_send_s)
        self._rto_s = self._computed_rto()  # a loss backs off only its own exchange
        self.tries = 0
        self._exchange_started_s = now
        self._give_up_at = now + self._give_up_s()
        self._sent(now)

    def _sent(self, now: float) -> None:
        """We sent something the vehicle must answer: the resend timer restarts."""
        self._last_send_s = now
        self.deadline = min(now + self._rto_s, self._give_up_at)

    def _sample_rtt(self, rtt: float) -> None:
        rtt = max(rtt, 0.0)
        self.min_rtt_s = rtt if self.min_rtt_s is None else min(self.min_rtt_s, rtt)
        if self.srtt_s is None:
            self.srtt_s, self._rttvar_s = rtt, rtt / 2.0
        else:
            self._rttvar_s = 0.75 * self._rttvar_s + 0.25 * abs(self.srtt_s - rtt)
            self.srtt_s = 0.875 * self.srtt_s + 0.125 * rtt

    def _computed_rto(self) -> float:
        if self.srtt_s is None:
            return self.timeouts.max_resend_s
        rto = self.srtt_s + 4.0 * self._rttvar_s
        floor = max(self.timeouts.min_resend_s, LINK_FLOOR_FACTOR * (self.min_rtt_s or 0.0))
        return min(max(rto, floor), self.timeouts.max_resend_s)

    def _waited(self, now: float) -> str:
        return f"{self.tries + 1} sends in {now - self._exchange_started_s:.1f} s"

    # --- helpers --------------------------------------------------------------------------------------------
    def _ack(self, result: int) -> mavlink.MAVLink_mission_ack_message:
        return mavlink.MAVLink_mission_ack_message(
            self.target_system, self.target_component, result, getattr(self, "mission_type", MISSION)
        )

    def _fail(self, error: MissionError) -> None:
        self.status = TransferStatus.FAILED
        self.error = error
        self.deadline = None

    def _finish(self) -> None:
        self.status = TransferStatus.DONE
        self.deadline = None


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
        self.mission_type = _check_mission_type(mission_type)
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
        if not self.running or not _type_matches(msg, self.mission_type):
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

    #: unanswered MISSION_REQUEST_INT for the first item before also trying the deprecated MISSION_REQUEST
    INT_FALLBACK_AFTER = 2

    def __init__(
        self,
        *,
        target_system: int,
        target_component: int = 1,
        mission_type: int = MISSION,
        timeouts: MissionTimeouts = DEFAULT_TIMEOUTS,
        window: int = 1,
    ) -> None:
        if not isinstance(window, int) or isinstance(window, bool) or not 1 <= window <= 64:
            raise ValueError(f"window must be an integer in 1..64, got {window!r}")
        super().__init__(target_system, target_component, timeouts)
        self.mission_type = _check_mission_type(mission_type)
        self.window = window
        self.count: int | None = None
        self.received: dict[int, MissionItem] = {}
        self.float_seqs: set[int] = set()  # items that came as MISSION_ITEM (float32 coordinates)
        self.use_int = True
        self.outstanding: set[int] = set()  # requested, not yet received
        # when each item was (last) requested, and those requested more than once: with a window of requests in
        # flight each answer is timed against its own request, and only if it was sent once (Karn's rule)
        self._requested_at: dict[int, float] = {}
        self._requested_again: set[int] = set()
        self._next_new = 0  # lowest seq never requested
        self.duplicates = 0
        self.stale_acks = 0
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

    def _request(self, seq: int) -> Message:
        """A request for ``seq``, sent now (``_last_send_s``: every caller restarted the resend timer first)."""
        self.outstanding.add(seq)
        if seq in self._requested_at:
            self._requested_again.add(seq)
        self._requested_at[seq] = self._last_send_s
        cls = mavlink.MAVLink_mission_request_int_message if self.use_int else mavlink.MAVLink_mission_request_message
        return cls(self.target_system, self.target_component, seq, self.mission_type)

    @property
    def first_missing(self) -> int | None:
        return min(self.outstanding) if self.outstanding else None

    def on_message(self, msg: Message, now: float) -> list[Message]:
        if not self.running or not _type_matches(msg, self.mission_type):
            return []
        kind = msg.get_type()
        if kind == "MISSION_COUNT":
            if self.count is not None:
                return []  # a duplicate (or the answer to a resent REQUEST_LIST)
            self.count = msg.count
            self._progress(now)
            return self._next()
        if kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            return self._on_item(msg, now)
        if kind == "MISSION_ACK" and msg.type == mavlink.MAV_MISSION_INVALID_SEQUENCE:
            # We only ever request seqs below the count: this answers a late request of an earlier download of a
            # longer list (duplicated or delayed by the link), not ours.
            self.stale_acks += 1
        elif kind == "MISSION_ACK" and msg.type != mavlink.MAV_MISSION_ACCEPTED:
            name = mission_result_name(msg.type)
            self._fail(MissionRejected(f"vehicle refused the download: {name}", result=msg.type,
                                       item_seq=self.first_missing, vehicle_state=UNCHANGED))  # fmt: skip
        return []

    def _on_item(self, msg: Message, now: float) -> list[Message]:
        if self.count is None or not 0 <= msg.seq < self.count:
            return []
        as_int = msg.get_type() == "MISSION_ITEM_INT"
        self.use_int = as_int  # answer in the form the vehicle speaks
        if msg.seq in self.received:
            self.duplicates += 1
            return []
        self.received[msg.seq] = MissionItem.from_message(msg)
        self.outstanding.discard(msg.seq)
        if not as_int:
            self.float_seqs.add(msg.seq)
        sent = self._requested_at.get(msg.seq)
        if sent is not None and msg.seq not in self._requested_again:
            self._sample_rtt(now - sent)
        self._progress(now, sample=False)
        return self._next()  # an unrequested (out-of-order) item just frees no window slot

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
                requests.append(self._request(self._next_new))
            self._next_new += 1
        return requests

    def _resend(self) -> list[Message]:
        """Ask again for every outstanding item (a window's worth at most)."""
        if self.count is None:
            return [self._request_list()]
        if not self.received and self.use_int and self.tries >= self.INT_FALLBACK_AFTER:
            self.use_int = False  # maybe the vehicle does not speak MISSION_REQUEST_INT
        return [self._request(seq) for seq in sorted(self.outstanding)]

    def _timeout_error(self, now: float) -> MissionError:
        if self.count is None:
            return MissionTransferTimeout(
                f"no MISSION_COUNT after {self._waited(now)} of MISSION_REQUEST_LIST", vehicle_state=UNCHANGED
            )
        return MissionTransferTimeout(
            f"item {self.first_missing} never arrived after {self._waited(now)} of its request "
            f"({len(self.received)} of {self.count} received)",
            item_seq=self.first_missing,
            vehicle_state=UNCHANGED,
        )


class ClearTransfer(Transfer):
    """MISSION_CLEAR_ALL, resent until the vehicle's MISSION_ACK."""

    def __init__(
        self,
        *,
        target_system: int,
        target_component: int = 1,
        mission_type: int = MISSION,
        timeouts: MissionTimeouts = DEFAULT_TIMEOUTS,
    ) -> None:
        super().__init__(target_system, target_component, timeouts)
        self.mission_type = _check_mission_type(mission_type)

    def _resend(self) -> list[Message]:
        return [mavlink.MAVLink_mission_clear_all_message(self.target_system, self.target_component, self.mission_type)]

    def on_message(self, msg: Message, now: float) -> list[Message]:
        if not self.running or msg.get_type() != "MISSION_ACK" or not _type_matches(msg, self.mission_type):
            return []
        if msg.type == mavlink.MAV_MISSION_ACCEPTED:
            self._finish()
        else:
            name = mission_result_name(msg.type)
            self._fail(MissionRejected(f"vehicle refused MISSION_CLEAR_ALL: {name}", result=msg.type,
                                       vehicle_state=KEEPS_PREVIOUS))  # fmt: skip
        return []

    def _timeout_error(self, now: float) -> MissionError:
        return MissionTransferTimeout(f"no MISSION_ACK after {self._waited(now)} of MISSION_CLEAR_ALL",
                                      vehicle_state=CLEAR_UNKNOWN)  # fmt: skip

    def cancel(self, now: float) -> list[Message]:
        if self.running:
            self.status = TransferStatus.CANCELLED
            self.error = MissionCancelled("clear cancelled by the caller", vehicle_state=CLEAR_UNKNOWN)
        return []

    def cancel_messages(self) -> list[Message]:
        return []  # a clear is one message: nothing to end on the vehicle


class SetCurrentTransfer(Transfer):
    """MISSION_SET_CURRENT, resent until MISSION_CURRENT reports the requested seq."""

    def __init__(
        self, seq: int, *, target_system: int, target_component: int = 1, timeouts: MissionTimeouts = DEFAULT_TIMEOUTS
    ) -> None:
        if not isinstance(seq, int) or isinstance(seq, bool) or not 0 <= seq <= 0xFFFF:
            raise ValueError(f"seq must be an integer in 0..65535, got {seq!r}")
        super().__init__(target_system, target_component, timeouts)
        self.seq = seq

    def _resend(self) -> list[Message]:
        return [mavlink.MAVLink_mission_set_current_message(self.target_system, self.target_component, self.seq)]

    def on_message(self, msg: Message, now: float) -> list[Message]:
        if not self.running or msg.get_type() != "MISSION_CURRENT":
            return []
        if msg.seq == self.seq:
            self._finish()
        elif 0 < getattr(msg, "total", 0) <= self.seq:  # MAVLink 2 extension: the vehicle's mission size
            message = f"item {self.seq} is not in the vehicle's mission of {msg.total} items"
            self._fail(MissionRejected(message, item_seq=self.seq, vehicle_state=CURRENT_UNCHANGED))
        return []

    def _timeout_error(self, now: float) -> MissionError:
        return MissionTransferTimeout(
            f"MISSION_CURRENT never showed item {self.seq} after {self._waited(now)} of MISSION_SET_CURRENT",
            item_seq=self.seq,
            vehicle_state=CURRENT_UNCHANGED,
        )

    def cancel(self, now: float) -> list[Message]:
        if self.running:
            self.status = TransferStatus.CANCELLED
            self.error = MissionCancelled("set current cancelled by the caller", item_seq=self.seq)
        return []

    def cancel_messages(self) -> list[Message]:
        return []


__all__ = [
    "BACKOFF",
    "CLEAR_UNKNOWN",
    "CURRENT_UNCHANGED",
    "DEFAULT_TIMEOUTS",
    "DIFFERS",
    "FENCE",
    "KEEPS_PREVIOUS",
    "MISSION",
    "RALLY",
    "UNCHANGED",
    "UNKNOWN_AFTER_ALL_SENT",
    "ClearTransfer",
    "DownloadResult",
    "DownloadTransfer",
    "MissionCancelled",
    "MissionTimeouts",
    "MissionVerifyFailed",
    "SetCurrentTransfer",
    "Transfer",
    "TransferStatus",
    "UploadTransfer",
]
