"""Mission upload, download, clear and set-current over MAVLink, client side, surviving a lossy radio link.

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
- Clear: MISSION_CLEAR_ALL until a MISSION_ACK, then read back. Set current: MISSION_SET_CURRENT until
  MISSION_CURRENT shows it (refused at once if MISSION_CURRENT.total says the item does not exist).

The protocol logic lives in pure state machines (``UploadTransfer``, ``DownloadTransfer``, ``ClearTransfer``,
``SetCurrentTransfer``): ``start(now)``, ``on_message(msg, now)``, ``on_tick(now)`` and ``cancel(now)`` each return
the messages to send, and ``status`` / ``error`` / ``result`` say how it ended. They do no I/O and read no clock,
so they are tested with a fake clock and a list as sender. ``MissionClient`` drives them over a
``gcs.connection.Connection``: it is event driven (it wakes on every received message and on the next deadline),
never holds the connection's send path, so an emergency stop sent from another thread is never queued behind a
transfer.

Timing (``MissionTimeouts``): an exchange fails after the spec's 1.5 s x (5 retries + 1) without progress, but
resends as soon as a retransmission timeout measured on this link expires (RFC 6298 style, backed off on loss),
so a 20 %-loss link costs little time and a dead link fails in bounded time. The final MISSION_ACK gets its own
wait (``ack_s``).

What the vehicle holds after a failure is always stated (``MissionError.vehicle_state``): a vehicle replaces its
mission only when an upload completes, so a failed or cancelled upload without an ACK leaves the previous mission
in place -- except when every item was sent and only the ACK is missing, where the outcome is unknown until a
download (``MissionClient.upload(verify=True)`` does that download and settles it).
"""

from __future__ import annotations

import contextlib
import enum
import math
import queue
import threading
import time
import weakref
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from autopilot.mission import LOCAL_FRAMES, PLAIN_FRAME, MissionItem, command_name, validate_item
from gcs.errors import MissionError, MissionRejected, MissionTransferTimeout, mission_result_name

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

ProgressCallback = Callable[[int, int], None]  # (items done, items total)

#: resend-interval growth per unanswered resend. Gentler than TCP's 2: on a lossy radio with 20 % loss each way a
#: resend fails 36 % of the time, and doubling makes the expected wait per loss more than twice the base interval.
BACKOFF = 1.5


class MissionCancelled(MissionError):
    """The caller cancelled a transfer; MAV_MISSION_OPERATION_CANCELLED was sent to the vehicle."""


class MissionVerifyFailed(MissionError):
    """The mission read back after an upload differs from the one sent (``item_seq`` is the first difference)."""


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
    """

    item_s: float = 1.5
    ack_s: float = 3.0
    retries: int = 5
    min_resend_s: float = 0.01
    max_resend_s: float = 0.5

    def __post_init__(self) -> None:
        for name in ("item_s", "ack_s", "min_resend_s", "max_resend_s"):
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


class TransferStatus(enum.Enum):
    RUNNING = "running"
    DONE = "done"
    FAILED = "failed"
    CANCELLED = "cancelled"


def _check_mission_type(mission_type: int) -> int:
    if mission_type not in (MISSION, FENCE, RALLY):
        raise ValueError(f"mission_type must be MAV_MISSION_TYPE_MISSION, _FENCE or _RALLY, got {mission_type!r}")
    return mission_type


def _type_matches(msg, mission_type: int) -> bool:
    return getattr(msg, "mission_type", MISSION) == mission_type


class _Transfer:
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
        self._rto_s = timeouts.max_resend_s
        self._last_send_s = 0.0
        self._give_up_at = 0.0
        self._exchange_started_s = 0.0

    @property
    def running(self) -> bool:
        return self.status is TransferStatus.RUNNING

    def start(self, now: float) -> list:
        raise NotImplementedError

    def on_message(self, msg, now: float) -> list:
        raise NotImplementedError

    def on_tick(self, now: float) -> list:
        """Resend when the resend timer expires; fail once the exchange made no progress for too long."""
        if not self.running or self.deadline is None or now < self.deadline:
            return []
        if now >= self._give_up_at:
            self._fail(self._timeout_error(now))
            return self._on_give_up()
        self.tries += 1
        self.resends += 1
        self._rto_s = min(self._rto_s * BACKOFF, self.timeouts.max_resend_s)  # back off while nothing comes back
        self._sent(now)
        return self._resend()

    def cancel(self, now: float) -> list:
        """Stop the transfer; returns MISSION_ACK OPERATION_CANCELLED when the vehicle is mid-transfer."""
        if not self.running:
            return []
        self.status = TransferStatus.CANCELLED
        self.error = MissionCancelled("transfer cancelled by the caller", vehicle_state=self._cancel_state())
        return [self._ack(mavlink.MAV_MISSION_OPERATION_CANCELLED)]

    # --- hooks ----------------------------------------------------------------------------------------------
    def _resend(self) -> list:
        raise NotImplementedError

    def _timeout_error(self, now: float) -> MissionError:
        raise NotImplementedError

    def _cancel_state(self) -> str:
        return UNCHANGED

    def _on_give_up(self) -> list:
        """Messages to send once the transfer timed out (none by default)."""
        return []

    def _give_up_s(self) -> float:
        return self.timeouts.give_up_s

    # --- timer helpers --------------------------------------------------------------------------------------
    def _begin(self, now: float) -> None:
        """The first message of the transfer was sent."""
        self.tries = 0
        self._exchange_started_s = now
        self._give_up_at = now + self._give_up_s()
        self._sent(now)

    def _progress(self, now: float) -> None:
        """The vehicle moved the transfer on: sample the round trip (only if nothing was resent: Karn's rule),
        restart the give-up time and the resend timer."""
        if self.tries == 0:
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
        if self.srtt_s is None:
            self.srtt_s, self._rttvar_s = rtt, rtt / 2.0
        else:
            self._rttvar_s = 0.75 * self._rttvar_s + 0.25 * abs(self.srtt_s - rtt)
            self.srtt_s = 0.875 * self.srtt_s + 0.125 * rtt

    def _computed_rto(self) -> float:
        if self.srtt_s is None:
            return self.timeouts.max_resend_s
        rto = self.srtt_s + 4.0 * self._rttvar_s
        return min(max(rto, self.timeouts.min_resend_s), self.timeouts.max_resend_s)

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


class UploadTransfer(_Transfer):
    """Client side of a mission upload; ``items`` are renumbered 0..n-1 in copies (the caller's stay untouched)."""

    def __init__(
        self,
        items: Sequence[MissionItem],
        *,
        target_system: int,
        target_component: int = 1,
        mission_type: int = MISSION,
        timeouts: MissionTimeouts = MissionTimeouts(),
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

    def start(self, now: float) -> list:
        self._begin(now)
        return [self._count_message()]

    def on_message(self, msg, now: float) -> list:
        if not self.running or not _type_matches(msg, self.mission_type):
            return []
        kind = msg.get_type()
        if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            return self._on_request(msg.seq, kind == "MISSION_REQUEST_INT", now)
        if kind == "MISSION_ACK":
            self._on_ack(msg.type)
        return []

    def _on_request(self, seq: int, as_int: bool, now: float) -> list:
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

    def _item_message(self, seq: int):
        item = self.items[seq]
        if self.last_int:
            return item.to_int_message(self.target_system, self.target_component)
        return item.to_float_message(self.target_system, self.target_component)

    def _resend(self) -> list:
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

    def _on_give_up(self) -> list:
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


class DownloadTransfer(_Transfer):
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
        timeouts: MissionTimeouts = MissionTimeouts(),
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
        self._next_new = 0  # lowest seq never requested
        self.duplicates = 0
        self.stale_acks = 0
        self.result: DownloadResult | None = None

    @property
    def progress(self) -> tuple[int, int]:
        return len(self.received), self.count or 0

    def start(self, now: float) -> list:
        self._begin(now)
        return [self._request_list()]

    def _request_list(self) -> mavlink.MAVLink_mission_request_list_message:
        return mavlink.MAVLink_mission_request_list_message(
            self.target_system, self.target_component, self.mission_type
        )

    def _request(self, seq: int):
        self.outstanding.add(seq)
        cls = mavlink.MAVLink_mission_request_int_message if self.use_int else mavlink.MAVLink_mission_request_message
        return cls(self.target_system, self.target_component, seq, self.mission_type)

    @property
    def first_missing(self) -> int | None:
        return min(self.outstanding) if self.outstanding else None

    def on_message(self, msg, now: float) -> list:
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

    def _on_item(self, msg, now: float) -> list:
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
        self._progress(now)
        return self._next()  # an unrequested (out-of-order) item just frees no window slot

    def _next(self) -> list:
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

    def _resend(self) -> list:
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


class ClearTransfer(_Transfer):
    """MISSION_CLEAR_ALL, resent until the vehicle's MISSION_ACK."""

    def __init__(
        self,
        *,
        target_system: int,
        target_component: int = 1,
        mission_type: int = MISSION,
        timeouts: MissionTimeouts = MissionTimeouts(),
    ) -> None:
        super().__init__(target_system, target_component, timeouts)
        self.mission_type = _check_mission_type(mission_type)

    def start(self, now: float) -> list:
        self._begin(now)
        return self._resend()

    def _resend(self) -> list:
        return [mavlink.MAVLink_mission_clear_all_message(self.target_system, self.target_component, self.mission_type)]

    def on_message(self, msg, now: float) -> list:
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

    def cancel(self, now: float) -> list:
        if self.running:
            self.status = TransferStatus.CANCELLED
            self.error = MissionCancelled("clear cancelled by the caller", vehicle_state=CLEAR_UNKNOWN)
        return []


class SetCurrentTransfer(_Transfer):
    """MISSION_SET_CURRENT, resent until MISSION_CURRENT reports the requested seq."""

    def __init__(
        self, seq: int, *, target_system: int, target_component: int = 1, timeouts: MissionTimeouts = MissionTimeouts()
    ) -> None:
        if not isinstance(seq, int) or isinstance(seq, bool) or not 0 <= seq <= 0xFFFF:
            raise ValueError(f"seq must be an integer in 0..65535, got {seq!r}")
        super().__init__(target_system, target_component, timeouts)
        self.seq = seq

    def start(self, now: float) -> list:
        self._begin(now)
        return self._resend()

    def _resend(self) -> list:
        return [mavlink.MAVLink_mission_set_current_message(self.target_system, self.target_component, self.seq)]

    def on_message(self, msg, now: float) -> list:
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

    def cancel(self, now: float) -> list:
        if self.running:
            self.status = TransferStatus.CANCELLED
            self.error = MissionCancelled("set current cancelled by the caller", item_seq=self.seq)
        return []


# --- verification -------------------------------------------------------------------------------------------
#: 1e-7 degree quantisation of MISSION_ITEM_INT, with a little room for the float64 -> int rounding
INT_DEG_TOLERANCE = 1.5e-7


@dataclass(frozen=True)
class ItemMismatch:
    seq: int
    field: str
    sent: float
    received: float

    def __str__(self) -> str:
        return f"item {self.seq}: {self.field} sent {self.sent!r}, vehicle holds {self.received!r}"


def _float32_equal(a: float, b: float) -> bool:
    """Params and z travel as float32 in both wire forms; NaN (the spec's "unset") equals NaN."""
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    return abs(a - b) <= max(abs(a), abs(b)) * 2.0**-23 + 1e-30


def _coordinate_equal(sent: MissionItem, field: str, received: MissionItem, int_form: bool) -> bool:
    """x/y: MISSION_ITEM_INT carries degrees * 1e7, local metres * 1e4, other frames raw integers."""
    a, b = getattr(sent, field), getattr(received, field)
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    if not int_form:
        return _float32_equal(a, b)
    if sent.is_global:
        return abs(a - b) <= INT_DEG_TOLERANCE
    if sent.frame in LOCAL_FRAMES:
        return abs(a - b) <= 0.6e-4
    return abs(a - b) <= 0.5


def compare_missions(
    sent: Sequence[MissionItem], received: Sequence[MissionItem], *, int_form: bool = True, home_replaced: bool = True
) -> list[ItemMismatch]:
    """Differences between the mission sent and the one read back, allowing for what the wire does to it.

    Allowed: 1e-7 degree quantisation of MISSION_ITEM_INT (float32 precision for the MISSION_ITEM form), *_INT
    frames read back as their plain twins (ArduPilot), and item 0 of a MISSION replaced by the vehicle's home
    (``home_replaced``: only its command is compared). ``current`` is not compared (the vehicle sets it).
    """
    mismatches: list[ItemMismatch] = []
    if len(sent) != len(received):
        return [ItemMismatch(min(len(sent), len(received)), "count", len(sent), len(received))]
    for seq, (a, b) in enumerate(zip(sent, received, strict=True)):
        if a.command != b.command:
            mismatches.append(ItemMismatch(seq, "command", a.command, b.command))
            continue
        if seq == 0 and home_replaced:
            continue
        if PLAIN_FRAME.get(a.frame, a.frame) != PLAIN_FRAME.get(b.frame, b.frame):
            mismatches.append(ItemMismatch(seq, "frame", a.frame, b.frame))
        if a.autocontinue != b.autocontinue:
            mismatches.append(ItemMismatch(seq, "autocontinue", a.autocontinue, b.autocontinue))
        for name in ("param1", "param2", "param3", "param4", "z"):
            if not _float32_equal(getattr(a, name), getattr(b, name)):
                mismatches.append(ItemMismatch(seq, name, getattr(a, name), getattr(b, name)))
        for name in ("x", "y"):
            if not _coordinate_equal(a, name, b, int_form):
                mismatches.append(ItemMismatch(seq, name, getattr(a, name), getattr(b, name)))
    return mismatches


# --- the client over a Connection ----------------------------------------------------------------------------
@dataclass(frozen=True)
class UploadReport:
    """How an upload went. ``ack_received`` is False when only verification proved the vehicle took it."""

    items: int
    elapsed_s: float
    verified: bool
    ack_received: bool
    int_form: bool  # the vehicle asked with MISSION_REQUEST_INT
    requests: int
    repeated_requests: int
    resends: int  # our resends after a timeout (MISSION_COUNT or an item)
    restarts: int = 0  # MISSION_COUNT sent again after the vehicle went silent mid-upload


_MISSION_TYPES = frozenset(
    {"MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK", "MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM",
     "MISSION_CURRENT"}
)  # fmt: skip

#: MISSION_COUNT.count is a uint16
MAX_ITEMS = 0xFFFF

#: item requests a download keeps in flight (1 = the spec's strict one-at-a-time)
DEFAULT_DOWNLOAD_WINDOW = 8

#: longest sleep of the drive loop, so a cancel event is noticed promptly
_MAX_WAIT_S = 0.05


_LOCKS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
_LOCKS_GUARD = threading.Lock()


def _transfer_lock(conn, target_system: int) -> threading.Lock:
    """One lock per (connection, vehicle): a vehicle serves one transfer per ground station at a time, so every
    MissionClient of that pair shares it (a second transfer waits instead of confusing the first)."""
    with _LOCKS_GUARD:
        per_conn = _LOCKS.setdefault(conn, {})
        return per_conn.setdefault(target_system, threading.Lock())


class MissionClient:
    """Mission transfers with one vehicle over a ``gcs.connection.Connection`` (one transfer at a time per
    connection and vehicle, shared by every client of that pair; calls from other threads wait).

    Examples
    --------
    >>> client = MissionClient(conn, target_system=1)          # doctest: +SKIP
    >>> report = client.upload(plan.items)                       # doctest: +SKIP
    >>> client.download()[1].x                                   # doctest: +SKIP
    """

    def __init__(
        self,
        conn,
        target_system: int,
        target_component: int = 1,
        *,
        clock: Callable[[], float] = time.monotonic,
        timeouts: MissionTimeouts = MissionTimeouts(),
        download_window: int = DEFAULT_DOWNLOAD_WINDOW,
    ) -> None:
        if not isinstance(target_system, int) or not 1 <= target_system <= 255:
            raise ValueError(f"target_system must be 1..255, got {target_system!r}")
        if not isinstance(download_window, int) or not 1 <= download_window <= 64:
            raise ValueError(f"download_window must be an integer in 1..64, got {download_window!r}")
        self.download_window = download_window
        self.conn = conn
        self.target_system = target_system
        self.target_component = target_component
        self.clock = clock
        self.timeouts = timeouts
        self._lock = _transfer_lock(conn, target_system)

    # --- public operations ----------------------------------------------------------------------------------
    def upload(
        self,
        items: Sequence[MissionItem],
        mission_type: int = MISSION,
        *,
        verify: bool = True,
        progress: ProgressCallback | None = None,
        cancel: threading.Event | None = None,
        check_items: bool = True,
    ) -> UploadReport:
        """Upload ``items`` (renumbered 0..n-1; for a MISSION item 0 is home) and, with ``verify``, read it back.

        ``check_items`` refuses, before anything is sent, an item the vehicle would reject (``validate_item``).
        Raises MissionRejected (item seq and MAV_MISSION_RESULT), MissionTransferTimeout, MissionCancelled or
        MissionVerifyFailed; each says what the vehicle holds.
        """
        items = list(items)
        if len(items) > MAX_ITEMS:
            raise MissionRejected(f"{len(items)} items is more than MISSION_COUNT can carry ({MAX_ITEMS}); "
                                  "nothing was sent", result=mavlink.MAV_MISSION_NO_SPACE,
                                  vehicle_state=KEEPS_PREVIOUS)  # fmt: skip
        for seq, item in enumerate(items):
            if not (math.isfinite(item.x) and math.isfinite(item.y)):  # MISSION_ITEM_INT has no NaN
                raise MissionRejected(
                    f"item {seq} ({command_name(item.command)}): x/y must be finite numbers, got {item.x!r}, "
                    f"{item.y!r} (MISSION_ITEM_INT cannot carry NaN); nothing was sent",
                    item_seq=seq, vehicle_state=KEEPS_PREVIOUS,
                )  # fmt: skip
        if check_items:
            for seq, item in enumerate(items):
                result = validate_item(item)
                if result != mavlink.MAV_MISSION_ACCEPTED:
                    raise MissionRejected(
                        f"item {seq} ({command_name(item.command)}) would be rejected: "
                        f"{mission_result_name(result)}; nothing was sent",
                        item_seq=seq, result=result, vehicle_state=KEEPS_PREVIOUS,
                    )  # fmt: skip
        with self._lock:
            started = self.clock()
            transfer = UploadTransfer(items, target_system=self.target_system, target_component=self.target_component,
                                      mission_type=mission_type, timeouts=self.timeouts)  # fmt: skip
            self._drive(transfer, cancel, progress)
            ack_received = transfer.status is TransferStatus.DONE
            if not ack_received and not (verify and transfer.ack_missing_only):
                assert transfer.error is not None
                raise transfer.error
            if verify:
                self._verify(transfer, cancel)
            return UploadReport(
                items=transfer.count, elapsed_s=self.clock() - started, verified=verify, ack_received=ack_received,
                int_form=transfer.last_int, requests=transfer.requests,
                repeated_requests=transfer.repeated_requests, resends=transfer.resends, restarts=transfer.restarts,
            )  # fmt: skip

    def download(
        self,
        mission_type: int = MISSION,
        progress: ProgressCallback | None = None,
        *,
        cancel: threading.Event | None = None,
    ) -> list[MissionItem]:
        """Read the vehicle's mission (for a MISSION, item 0 is the vehicle's home on ArduPilot-like vehicles)."""
        with self._lock:
            return list(self._download(mission_type, progress, cancel).items)

    def clear(self, mission_type: int = MISSION, *, verify: bool = True) -> None:
        """Clear the vehicle's mission of ``mission_type`` (MISSION_CLEAR_ALL, confirmed by MISSION_ACK).

        With ``verify`` the list is read back: a late copy of an earlier ACK cannot pass for the clear's. A
        MISSION list may keep item 0, the vehicle's home (ArduPilot does).
        """
        with self._lock:
            self._run(ClearTransfer(target_system=self.target_system, target_component=self.target_component,
                                    mission_type=mission_type, timeouts=self.timeouts), None, None)  # fmt: skip
            if not verify:
                return
            left = len(self._download(mission_type, None, None).items)
            if left > (1 if mission_type == MISSION else 0):
                raise MissionVerifyFailed(f"the vehicle still holds {left} items after MISSION_CLEAR_ALL",
                                          vehicle_state=DIFFERS)  # fmt: skip

    def set_current(self, seq: int) -> None:
        """Make ``seq`` the current item (MISSION_SET_CURRENT, confirmed by MISSION_CURRENT)."""
        with self._lock:
            self._run(SetCurrentTransfer(seq, target_system=self.target_system,
                                           target_component=self.target_component, timeouts=self.timeouts),
                        None, None)  # fmt: skip

    # --- internals ------------------------------------------------------------------------------------------
    def _download(self, mission_type: int, progress, cancel) -> DownloadResult:
        transfer = DownloadTransfer(target_system=self.target_system, target_component=self.target_component,
                                    mission_type=mission_type, timeouts=self.timeouts,
                                    window=self.download_window)  # fmt: skip
        self._run(transfer, cancel, progress)
        assert transfer.result is not None
        return transfer.result

    def _verify(self, upload: UploadTransfer, cancel) -> None:
        try:
            readback = self._download(upload.mission_type, None, cancel)
        except MissionError as exc:
            state = UNKNOWN_AFTER_ALL_SENT if upload.status is not TransferStatus.DONE else "the vehicle accepted it"
            raise type(exc)(f"upload done but verification download failed: {exc.reason}",
                            item_seq=exc.item_seq, result=exc.result, vehicle_state=state) from exc  # fmt: skip
        mismatches = compare_missions(upload.items, readback.items, int_form=readback.int_form,
                                      home_replaced=upload.mission_type == MISSION)  # fmt: skip
        if mismatches:
            more = f" (and {len(mismatches) - 1} more)" if len(mismatches) > 1 else ""
            raise MissionVerifyFailed(f"verification failed: {mismatches[0]}{more}", item_seq=mismatches[0].seq,
                                      vehicle_state=DIFFERS)  # fmt: skip

    def _accepts(self, msg) -> bool:
        """Only messages from our vehicle, addressed to us (or broadcast)."""
        if msg.get_srcSystem() != self.target_system:
            return False
        if self.target_component and msg.get_srcComponent() != self.target_component:
            return False
        for field, ours in (("target_system", "source_system"), ("target_component", "source_component")):
            target, own_id = getattr(msg, field, 0), getattr(self.conn, ours, None)
            if target and own_id is not None and target != own_id:
                return False  # addressed to another ground station
        return True

    def _drive(self, transfer: _Transfer, cancel: threading.Event | None, progress: ProgressCallback | None) -> None:
        """Run ``transfer`` to its end: wake on each message or deadline, send what it asks for."""
        inbox: queue.SimpleQueue = queue.SimpleQueue()

        def deliver(msg) -> None:
            if self._accepts(msg):
                inbox.put(msg)

        unsubscribe = self.conn.subscribe(deliver, types=set(_MISSION_TYPES))
        last_progress = None
        try:
            self._send(transfer.start(self.clock()))
            while transfer.running:
                if cancel is not None and cancel.is_set():
                    self._send(transfer.cancel(self.clock()))
                    break
                wait = _MAX_WAIT_S if transfer.deadline is None else transfer.deadline - self.clock()
                try:
                    msg = inbox.get(timeout=min(max(wait, 0.0), _MAX_WAIT_S))
                except queue.Empty:
                    msg = None
                now = self.clock()
                out = transfer.on_message(msg, now) if msg is not None else []
                out += transfer.on_tick(now)
                self._send(out)
                current = getattr(transfer, "progress", None)
                if progress is not None and current is not None and current != last_progress:
                    last_progress = current
                    progress(*current)
        except BaseException:
            # A progress callback that raised, or Ctrl-C: do not leave the vehicle waiting mid-transfer.
            with contextlib.suppress(Exception):
                self._send(transfer.cancel(self.clock()))
            raise
        finally:
            unsubscribe()

    def _run(self, transfer: _Transfer, cancel: threading.Event | None, progress: ProgressCallback | None) -> None:
        self._drive(transfer, cancel, progress)
        if transfer.error is not None:
            raise transfer.error

    def _send(self, messages: list) -> None:
        for msg in messages:
            self.conn.send(msg)


__all__ = [
    "ClearTransfer",
    "DownloadResult",
    "DownloadTransfer",
    "ItemMismatch",
    "MissionCancelled",
    "MissionClient",
    "MissionTimeouts",
    "MissionVerifyFailed",
    "SetCurrentTransfer",
    "TransferStatus",
    "UploadReport",
    "UploadTransfer",
    "compare_missions",
]
