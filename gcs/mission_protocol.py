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
  MISSION_ITEM (or not at all to the INT form) is asked with MISSION_REQUEST. A vehicle that keeps a download
  session and drops it (MAVSDK, PX4) is asked with MISSION_REQUEST_LIST again once items stop arriving for a third
  of the give-up time, at most twice.
- Clear: MISSION_CLEAR_ALL until a MISSION_ACK (the client then reads back). Set current: MISSION_SET_CURRENT until
  MISSION_CURRENT shows it (refused at once if MISSION_CURRENT.total says the item does not exist).

The protocol logic lives in pure state machines (``gcs.mission_upload.UploadTransfer``,
``gcs.mission_download.DownloadTransfer``, and here ``ClearTransfer``, ``SetCurrentTransfer`` and their base
``Transfer``): ``start(now)``, ``on_message(msg, now)``, ``on_tick(now)`` and ``cancel(now)`` each return
the messages to send, and ``status`` / ``error`` / ``result`` say how it ended. They do no I/O and read no clock,
so they are tested with a fake clock and a list as sender. ``gcs.mission_transfer.MissionClient`` drives them over
a ``gcs.connection.Connection``.

Timing (``MissionTimeouts``): an exchange fails after the spec's 1.5 s x (5 retries + 1) without progress, but
resends as soon as a retransmission timeout measured on this link expires (RFC 6298 style, backed off on loss),
so a 20 %-loss link costs little time and a dead link fails in bounded time. The final MISSION_ACK gets its own
wait (``ack_s``). Each round trip is timed against the send that drew it, and only when that went out once (Karn's
rule); the timer never falls under 1.5 x the shortest round trip (the link's floor). On a link slower than
``max_resend_s`` allows, the give-up times grow with the measured round trip, and the overall bound with it and
the item count (``TOTAL_RTTS_PER_ITEM`` round trips per item, at most ``TOTAL_SCALE_MAX`` x ``total_s``). A
transfer can start from the link's round trip measured before (``link_rtt_s``: the shore app passes its TIMESYNC
figure), so even its first resend fits the link.

What the vehicle holds after a failure is always stated (``MissionError.vehicle_state``): a vehicle replaces its
mission only when an upload completes, so a failed or cancelled upload without an ACK leaves the previous mission
in place -- except when every item was sent and only the ACK is missing, where the outcome is unknown until a
download (``MissionClient.upload(verify=True)`` does that download and settles it, with
``gcs.mission_compare``).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.errors import MissionCancelled, MissionError, MissionRejected, MissionTransferTimeout, mission_result_name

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
#: on a link slower than ``max_resend_s`` allows, the resend interval may grow to this many smoothed round trips
#: (a 1 s radio path must not be flooded with resends every half second), and the give-up times with it
LINK_CEILING_FACTOR = 2.0
#: the overall bound is at least this many smoothed round trips per item: a long mission on a slow link has time
#: (one round trip per item is what the protocol takes, the rest is for losses) -- but never more than
#: ``TOTAL_SCALE_MAX`` x ``total_s``, so a vehicle that announces 65,535 items still cannot hold a transfer for hours
TOTAL_RTTS_PER_ITEM = 8.0
TOTAL_SCALE_MAX = 4.0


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


def check_mission_type(mission_type: int) -> int:
    if mission_type not in (MISSION, FENCE, RALLY):
        raise ValueError(f"mission_type must be MAV_MISSION_TYPE_MISSION, _FENCE or _RALLY, got {mission_type!r}")
    return mission_type


def type_matches(msg: Message, mission_type: int) -> bool:
    return getattr(msg, "mission_type", MISSION) == mission_type


class Transfer:
    """Shared bookkeeping: status, the resend timer (adaptive) and the give-up time of the current exchange.

    ``deadline`` is when ``on_tick`` next has something to do (resend or give up); a driver sleeps until then or
    until a message arrives.
    """

    def __init__(
        self, target_system: int, target_component: int, timeouts: MissionTimeouts, link_rtt_s: float | None = None
    ) -> None:
        if link_rtt_s is not None and not (math.isfinite(link_rtt_s) and link_rtt_s > 0):
            raise ValueError(f"link_rtt_s must be a positive number of seconds or None, got {link_rtt_s!r}")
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
        if link_rtt_s is not None:  # the link's round trip measured before (TIMESYNC): the first timer fits it
            self.srtt_s, self._rttvar_s, self.min_rtt_s = link_rtt_s, link_rtt_s / 2.0, link_rtt_s
            self._rto_s = self._computed_rto()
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
        done, total = getattr(self, "progress", (0, 0))
        scaled_s = min(TOTAL_RTTS_PER_ITEM * (self.srtt_s or 0.0) * total, TOTAL_SCALE_MAX * self.timeouts.total_s)
        total_s = max(self.timeouts.total_s, scaled_s)
        if self._transfer_started_s is not None and now - self._transfer_started_s >= total_s:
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
        self._rto_s = min(self._rto_s * BACKOFF, self._ceiling_s())  # back off while nothing comes back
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
        return self._link_bound(self.timeouts.give_up_s)

    def _link_bound(self, base_s: float, sends: int | None = None) -> float:
        """``base_s``, or the time ``sends`` (the spec's retries + 1) resends take at the slowest interval this
        link allows, if that is longer: the give-up times grow with a slow link's round trip."""
        count = self.timeouts.retries + 1 if sends is None else sends
        return max(base_s, count * self._ceiling_s())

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
        return min(max(rto, floor), self._ceiling_s())

    def _ceiling_s(self) -> float:
        """The longest resend interval: ``max_resend_s``, or more on a link whose round trip is longer."""
        return max(self.timeouts.max_resend_s, LINK_CEILING_FACTOR * (self.srtt_s or 0.0))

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
        self.mission_type = check_mission_type(mission_type)

    def _resend(self) -> list[Message]:
        return [mavlink.MAVLink_mission_clear_all_message(self.target_system, self.target_component, self.mission_type)]

    def on_message(self, msg: Message, now: float) -> list[Message]:
        if not self.running or msg.get_type() != "MISSION_ACK" or not type_matches(msg, self.mission_type):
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
    "LINK_CEILING_FACTOR",
    "TOTAL_RTTS_PER_ITEM",
    "TOTAL_SCALE_MAX",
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
    "MissionTimeouts",
    "SetCurrentTransfer",
    "Transfer",
    "TransferStatus",
    "check_mission_type",
    "type_matches",
]
