"""Log download over MAVLink, as ground stations fetch ArduPilot's dataflash logs: LOG_REQUEST_LIST for the
LOG_ENTRYs, LOG_REQUEST_DATA for a window of bytes answered by LOG_DATA packets (90 bytes each, at their offset),
LOG_REQUEST_END when done.

A lossy link loses packets: what a window still lacks is asked for again (each missing range alone) as soon as the
answer's last packet is heard, or ``reply_s`` after the last packet heard, until ``attempts`` requests in a row
brought nothing new; then LogDownloadError names the log and the bytes. The bytes received are kept in ``chunks``
(offset -> bytes), which the caller may keep and pass again to resume a download that failed. Every wait is bounded;
nothing here runs on the receive thread but the filing.
"""

from __future__ import annotations

import contextlib
import queue
import time
from collections.abc import Callable
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.connection import Connection, Message
from gcs.errors import LogDownloadError

CHUNK = 90  # LOG_DATA.data
_QUEUE = 8192


@dataclass(frozen=True)
class LogEntry:
    id: int
    num_logs: int
    time_utc: int  # s since the epoch (0: unknown)
    size: int  # bytes, as listed


@dataclass(frozen=True)
class LogTimeouts:
    reply_s: float = 1.0  # after the request or the last packet heard
    attempts: int = 8  # requests in a row that bring nothing new, then it gives up
    window_bytes: int = CHUNK * 32  # asked for at once (a SiK radio: smaller)

    def __post_init__(self) -> None:
        if not 0.0 < self.reply_s <= 60.0:
            raise ValueError(f"reply_s must be in (0, 60] s, got {self.reply_s!r}")
        if not 1 <= self.attempts <= 100:
            raise ValueError(f"attempts must be 1..100, got {self.attempts!r}")
        if self.window_bytes < CHUNK or self.window_bytes % CHUNK:
            raise ValueError(f"window_bytes must be a multiple of {CHUNK}, got {self.window_bytes!r}")


class LogClient:
    """Lists and reads the logs of ``(system_id, component)`` on ``conn``."""

    def __init__(self, conn: Connection, system_id: int, component: int, *,
                 timeouts: LogTimeouts | None = None) -> None:  # fmt: skip
        self.conn = conn
        self.system_id = system_id
        self.component = component
        self.timeouts = timeouts or LogTimeouts()
        self.requests = 0  # LOG_REQUEST_* sent (for tests and figures)
        self.requested_bytes = 0  # asked for by LOG_REQUEST_DATA

    def _inbox(self, kind: str) -> tuple[queue.Queue[Message], Callable[[], None]]:
        inbox: queue.Queue[Message] = queue.Queue(maxsize=_QUEUE)

        def on_message(msg: Message) -> None:
            if (msg.get_srcSystem(), msg.get_srcComponent()) == (self.system_id, self.component):
                with contextlib.suppress(queue.Full):  # the reader fell behind: lost as on the link, asked again
                    inbox.put_nowait(msg)

        return inbox, self.conn.subscribe(on_message, (kind,))

    def _send(self, msg: Message) -> None:
        self.requests += 1
        self.conn.send(msg)

    def list_logs(self) -> list[LogEntry]:
        """Every log the vehicle lists, by id. LogDownloadError when it does not answer, or not with all of them."""
        inbox, unsubscribe = self._inbox("LOG_ENTRY")
        entries: dict[int, LogEntry] = {}
        count: int | None = None
        try:
            for _attempt in range(self.timeouts.attempts):
                missing = [] if count is None else [i for i in range(1, count + 1) if i not in entries]
                start, end = (0, 0xFFFF) if count is None else (missing[0], missing[-1])
                self._send(mavlink.MAVLink_log_request_list_message(self.system_id, self.component, start, end))
                for msg in _Drain(inbox, self.timeouts.reply_s):
                    if msg.num_logs == 0:
                        return []
                    count = int(msg.num_logs)
                    if 1 <= msg.id <= count:
                        entries[int(msg.id)] = LogEntry(int(msg.id), count, int(msg.time_utc), int(msg.size))
                    if len(entries) >= count:
                        break
                if count is not None and len(entries) >= count:
                    return [entries[i] for i in range(1, count + 1)]
        finally:
            unsubscribe()
        if count is None:
            raise LogDownloadError(f"no LOG_ENTRY from {self.system_id}/{self.component} after "
                                   f"{self.timeouts.attempts} LOG_REQUEST_LISTs")  # fmt: skip
        raise LogDownloadError(f"{count - len(entries)} of {count} LOG_ENTRYs from {self.system_id}/{self.component} "
                               f"missing after {self.timeouts.attempts} LOG_REQUEST_LISTs")  # fmt: skip

    def read(self, log_id: int, end: int, *, chunks: dict[int, bytes] | None = None,
             progress: Callable[[int, int], None] | None = None) -> bytes:  # fmt: skip
        """Bytes 0..``end`` of log ``log_id`` (what ``chunks`` holds already is not asked for again; what arrives is
        added to it). LogDownloadError when ``attempts`` requests in a row bring nothing new, or the log is shorter."""
        if end < 0:
            raise ValueError(f"end must be >= 0, got {end}")
        got = chunks if chunks is not None else {}
        want = range(0, end, CHUNK)
        for ofs in want:  # a piece cut short by an earlier, shorter read is not this read's
            if ofs in got and len(got[ofs]) < min(CHUNK, end - ofs):
                del got[ofs]
        inbox, unsubscribe = self._inbox("LOG_DATA")
        try:
            while missing := [ofs for ofs in want if ofs not in got]:
                window = [ofs for ofs in missing if ofs < missing[0] + self.timeouts.window_bytes]
                idle = 0  # requests in a row that brought nothing new (bounded: each other one brings a piece)
                while window:
                    if idle >= self.timeouts.attempts:
                        upto = min(end, window[-1] + CHUNK)
                        raise LogDownloadError(f"log {log_id}: bytes {window[0]}..{upto} of {end} not received after "
                                               f"{idle} LOG_REQUEST_DATAs in a row")  # fmt: skip
                    last = window[-1]
                    for first, upto in _runs(window, end):  # only what is missing: one request per gap
                        self.requested_bytes += upto - first
                        self._send(mavlink.MAVLink_log_request_data_message(self.system_id, self.component, log_id,
                                                                            first, upto - first))  # fmt: skip
                    for msg in _Drain(inbox, self.timeouts.reply_s):
                        self._file(msg, log_id, end, got)
                        if msg.id == log_id and msg.ofs == last or all(ofs in got for ofs in window):
                            break  # all here, or the answer's last packet: what is missing was lost, ask again
                    still = [ofs for ofs in window if ofs not in got]
                    idle = idle + 1 if len(still) == len(window) else 0
                    window = still
                if progress is not None:
                    progress(sum(1 for ofs in want if ofs in got) * CHUNK, end)
        finally:
            unsubscribe()
        return b"".join(got[ofs] for ofs in want)[:end]

    @staticmethod
    def _file(msg: Message, log_id: int, end: int, got: dict[int, bytes]) -> None:
        if msg.id != log_id:
            return
        ofs, count = int(msg.ofs), int(msg.count)
        if count == 0 and ofs < end:
            raise LogDownloadError(f"log {log_id}: the vehicle says it ends at byte {ofs}, {end} were expected")
        if ofs % CHUNK or ofs >= end or count > CHUNK:
            return  # not one of ours (another reader's window): ignored
        expected = min(CHUNK, end - ofs)
        if count < expected:
            raise LogDownloadError(f"log {log_id}: {count} bytes at {ofs}, {expected} expected (the log is shorter)")
        got[ofs] = bytes(msg.data[:expected])

    def end(self) -> None:
        """LOG_REQUEST_END: the vehicle may drop what it kept for the transfer."""
        self._send(mavlink.MAVLink_log_request_end_message(self.system_id, self.component))


def _runs(offsets: list[int], end: int) -> list[tuple[int, int]]:
    """The contiguous (first byte, end byte) ranges of these chunk offsets (ascending)."""
    runs: list[tuple[int, int]] = []
    for ofs in offsets:
        if runs and runs[-1][1] == ofs:
            runs[-1] = (runs[-1][0], min(end, ofs + CHUNK))
        else:
            runs.append((ofs, min(end, ofs + CHUNK)))
    return runs


class _Drain:
    """Messages as they arrive, until none for ``quiet_s`` (bounded: a peer that never stops still ends it after
    ``quiet_s * 60``)."""

    def __init__(self, inbox: queue.Queue[Message], quiet_s: float) -> None:
        self.inbox = inbox
        self.quiet_s = quiet_s
        self.until = time.monotonic() + quiet_s * 60.0

    def __iter__(self) -> _Drain:
        return self

    def __next__(self) -> Message:
        if time.monotonic() > self.until:
            raise StopIteration
        try:
            return self.inbox.get(timeout=self.quiet_s)
        except queue.Empty:
            raise StopIteration from None


__all__ = ["CHUNK", "LogClient", "LogEntry", "LogTimeouts"]
