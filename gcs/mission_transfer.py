"""Mission upload, download, clear and set-current with one vehicle over a MAVLink connection, surviving a lossy
radio link: ``MissionClient``.

It runs the pure state machines of ``gcs.mission_protocol`` (upload and download in ``gcs.mission_upload`` and
``gcs.mission_download``) over a ``gcs.connection.Connection``. It is event driven
(it wakes on every received message and on the next deadline of the transfer, never sleeps a fixed time) and never
holds the connection's send path, so an emergency stop sent from another thread is never queued behind a transfer.
An upload is verified by reading the mission back and comparing it with ``gcs.mission_compare``; that read-back also
settles an upload whose final MISSION_ACK was lost. Every failure is a ``gcs.errors.MissionError`` naming the item,
the MAV_MISSION_RESULT and what the vehicle now holds.
"""

from __future__ import annotations

import math
import threading
import time
import weakref
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.driver import ProgressCallback, drive
from gcs.errors import MissionError, MissionRejected, MissionVerifyFailed, mission_result_name
from gcs.mission_compare import compare_missions
from gcs.mission_download import DownloadResult, DownloadTransfer
from gcs.mission_protocol import (
    DEFAULT_TIMEOUTS,
    DIFFERS,
    KEEPS_PREVIOUS,
    MISSION,
    UNKNOWN_AFTER_ALL_SENT,
    ClearTransfer,
    MissionTimeouts,
    SetCurrentTransfer,
    Transfer,
    TransferStatus,
)
from gcs.mission_upload import MAX_SEND_AHEAD, UploadTransfer
from usvcore.mission import MissionItem, check_item, command_name

if TYPE_CHECKING:
    from gcs.connection import Connection, Message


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
    sent_ahead: int = 0  # items sent with a resend before the vehicle asked for them
    upload_s: float = 0.0  # of elapsed_s, the upload itself (the rest is the verifying read-back)
    readback_resends: int = 0  # item requests the read-back sent again


_MISSION_TYPES = frozenset(
    {"MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK", "MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM",
     "MISSION_CURRENT"}
)  # fmt: skip

#: MISSION_COUNT.count is a uint16
MAX_ITEMS = 0xFFFF

#: items an upload to ArduPilot sends past the one requested (it takes in-order items unasked: see
#: ``gcs.mission_upload.UploadTransfer``); a lost one costs a resend, so a few are enough to cut the round trips
ARDUPILOT_SEND_AHEAD = 2
ARDUPILOT = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA

#: most item requests a download keeps in flight (1 = the spec's strict one-at-a-time); within it the window fits
#: what the link delivers in a round trip (``DownloadTransfer._pace``)
DEFAULT_DOWNLOAD_WINDOW = 32

_LOCKS: weakref.WeakKeyDictionary[Connection, dict[int, threading.Lock]] = weakref.WeakKeyDictionary()
_LOCKS_GUARD = threading.Lock()


def _transfer_lock(conn: Connection, target_system: int) -> threading.Lock:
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
        conn: Connection,
        target_system: int,
        target_component: int = 1,
        *,
        clock: Callable[[], float] = time.monotonic,
        timeouts: MissionTimeouts = DEFAULT_TIMEOUTS,
        download_window: int = DEFAULT_DOWNLOAD_WINDOW,
        link_rtt_s: Callable[[], float | None] | None = None,
        send_ahead: int | None = None,
    ) -> None:
        """``link_rtt_s`` gives the link's round trip measured outside the transfers (s; None: not known), read
        as each transfer starts: its first resend timer and give-up times fit the link from the start.
        ``send_ahead``: items an upload sends past the one requested (``UploadTransfer``); None: chosen per
        upload from the vehicle's HEARTBEAT, ``ARDUPILOT_SEND_AHEAD`` for ArduPilot (which takes them), else 0
        (the spec's one item per round trip)."""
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
        self.link_rtt_s = link_rtt_s
        if send_ahead is not None and not (isinstance(send_ahead, int) and 0 <= send_ahead <= MAX_SEND_AHEAD):
            raise ValueError(f"send_ahead must be None or an integer in 0..{MAX_SEND_AHEAD}, got {send_ahead!r}")
        self.send_ahead = send_ahead
        self._lock = _transfer_lock(conn, target_system)

    @property
    def busy(self) -> bool:
        """A transfer with this vehicle over this connection is running (a new call would wait for it): lets an
        app answer "busy" at once instead of blocking."""
        return self._lock.locked()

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
                check = check_item(item)
                if not check.ok:
                    reason = check.reason.split(": ", 1)[-1]  # check_item names the item by its own seq
                    raise MissionRejected(
                        f"item {seq} ({command_name(item.command)}) would be rejected: "
                        f"{mission_result_name(check.result)} ({reason}); nothing was sent",
                        item_seq=seq, result=check.result, vehicle_state=KEEPS_PREVIOUS,
                    )  # fmt: skip
        with self._lock:
            started = self.clock()
            transfer = UploadTransfer(items, target_system=self.target_system, target_component=self.target_component,
                                      mission_type=mission_type, timeouts=self.timeouts,
                                      link_rtt_s=self._link_rtt(), send_ahead=self._send_ahead())  # fmt: skip
            self._drive(transfer, cancel, progress)
            ack_received = transfer.status is TransferStatus.DONE
            if not ack_received and not (verify and transfer.ack_missing_only):
                assert transfer.error is not None
                raise transfer.error
            upload_s = self.clock() - started
            readback_resends = self._verify(transfer, cancel) if verify else 0
            return UploadReport(
                items=transfer.count, elapsed_s=self.clock() - started, verified=verify, ack_received=ack_received,
                int_form=transfer.last_int, requests=transfer.requests,
                repeated_requests=transfer.repeated_requests, resends=transfer.resends, restarts=transfer.restarts,
                sent_ahead=transfer.sent_ahead, upload_s=upload_s, readback_resends=readback_resends,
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
    def _download(
        self, mission_type: int, progress: ProgressCallback | None, cancel: threading.Event | None
    ) -> DownloadResult:
        result = self._download_transfer(mission_type, progress, cancel).result
        assert result is not None
        return result

    def _download_transfer(
        self, mission_type: int, progress: ProgressCallback | None, cancel: threading.Event | None
    ) -> DownloadTransfer:
        """A download run to its end (its ``result`` set; a failure raised)."""
        transfer = DownloadTransfer(target_system=self.target_system, target_component=self.target_component,
                                    mission_type=mission_type, timeouts=self.timeouts,
                                    window=self.download_window, link_rtt_s=self._link_rtt(),
                                    any_order=self._autopilot() == ARDUPILOT)  # fmt: skip
        self._run(transfer, cancel, progress)
        assert transfer.result is not None
        return transfer

    def _send_ahead(self) -> int:
        if self.send_ahead is not None:
            return self.send_ahead
        return ARDUPILOT_SEND_AHEAD if self._autopilot() == ARDUPILOT else 0

    def _autopilot(self) -> int | None:
        """The vehicle's MAV_AUTOPILOT from its HEARTBEAT (None: not known)."""
        links = getattr(self.conn, "link", None)  # a Connection; a test's bare link may not track vehicles
        link = links(self.target_system) if links is not None else None
        return link.autopilot if link is not None else None

    def _link_rtt(self) -> float | None:
        """The link's round trip now, if known and plausible (a positive, finite number of seconds)."""
        rtt = self.link_rtt_s() if self.link_rtt_s is not None else None
        return rtt if rtt is not None and math.isfinite(rtt) and rtt > 0 else None

    def _verify(self, upload: UploadTransfer, cancel: threading.Event | None) -> int:
        """Read the list back and compare; returns the read-back's resends."""
        try:
            download = self._download_transfer(upload.mission_type, None, cancel)
            assert download.result is not None
            readback = download.result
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
        return download.resends

    def _accepts(self, msg: Message) -> bool:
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

    def _drive(self, transfer: Transfer, cancel: threading.Event | None, progress: ProgressCallback | None) -> None:
        """Run ``transfer`` to its end: wake on each message or deadline, send what it asks for."""
        drive(self.conn, transfer, types=_MISSION_TYPES, accept=self._accepts, clock=self.clock, progress=progress,
              cancel=cancel)  # fmt: skip

    def _run(self, transfer: Transfer, cancel: threading.Event | None, progress: ProgressCallback | None) -> None:
        self._drive(transfer, cancel, progress)
        if transfer.error is not None:
            raise transfer.error


__all__ = ["ARDUPILOT_SEND_AHEAD", "DEFAULT_DOWNLOAD_WINDOW", "MAX_ITEMS", "MissionClient", "UploadReport"]
