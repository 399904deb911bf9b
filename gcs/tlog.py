"""Telemetry logs (.tlog): every MAVLink message received, in the format MAVProxy and Mission Planner replay.

A .tlog is a plain concatenation of records, each

    8 bytes   big-endian unsigned microseconds since the Unix epoch (wall clock at reception)
    N bytes   the raw MAVLink packet as it came off the link (v1 or v2, signature included)

pymavlink's reader (``mavutil.mavlink_connection("x.tlog")``) gives each message back with ``msg._timestamp``
in seconds. As in pymavlink's own writer, the two lowest bits of the timestamp carry a link id (0..3), so a
timestamp is stored to a 4 microsecond resolution.

``TlogWriter`` is safe to call from several threads (a connection's receive thread and a sender logging what
it sent), flushes at most ``flush_interval_s`` after a write and always on ``flush()``/``close()``, and can be
given straight to ``Connection.subscribe`` as the callback.
"""

from __future__ import annotations

import struct
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType

from pymavlink import mavutil

_TIMESTAMP = struct.Struct(">Q")
_LINK_BITS = 0x3


def tlog_record(raw: bytes, time_s: float, link_id: int = 0) -> bytes:
    """One .tlog record: the timestamp (µs, low two bits = ``link_id``) followed by the raw packet."""
    if not 0 <= link_id <= _LINK_BITS:
        raise ValueError(f"link_id must be 0..3, got {link_id!r}")
    if not raw:
        raise ValueError("raw MAVLink packet is empty")
    usec = (int(time_s * 1e6) & ~_LINK_BITS) | link_id
    return _TIMESTAMP.pack(usec) + bytes(raw)


class TlogWriter:
    """Append received MAVLink messages to a .tlog file.

    Parameters
    ----------
    path:
        File to write. An existing file is replaced unless ``append`` is true.
    clock:
        Wall-clock source in seconds since the epoch (``time.time``); a test may pass a fake.
    flush_interval_s:
        Longest time written data may sit in the buffer; 0 flushes after every message.
    """

    def __init__(
        self,
        path: str | Path,
        *,
        append: bool = False,
        clock: Callable[[], float] = time.time,
        flush_interval_s: float = 1.0,
    ) -> None:
        if flush_interval_s < 0:
            raise ValueError(f"flush_interval_s must be >= 0, got {flush_interval_s!r}")
        self.path = Path(path)
        self._clock = clock
        self._flush_interval_s = flush_interval_s
        self._lock = threading.Lock()
        self._file = self.path.open("ab" if append else "wb")
        self._last_flush = clock()
        self.messages_written = 0

    # --- writing ------------------------------------------------------------------------------------------
    def write(self, msg: mavutil.mavlink.MAVLink_message, time_s: float | None = None, link_id: int = 0) -> None:
        """Log one received message (a pymavlink message with its raw bytes). BAD_DATA is not logged."""
        if msg.get_type() == "BAD_DATA":
            return  # not a MAVLink packet: pymavlink's own writer skips these too
        raw = msg.get_msgbuf()
        if not raw:
            raise ValueError(
                f"{msg.get_type()} message has no raw bytes: only received or packed messages can be logged"
            )
        self.write_raw(raw, time_s, link_id)

    def write_raw(self, raw: bytes, time_s: float | None = None, link_id: int = 0) -> None:
        """Log one raw MAVLink packet, stamped ``time_s`` (default: the clock now)."""
        now = self._clock()
        record = tlog_record(raw, now if time_s is None else time_s, link_id)
        with self._lock:
            if self._file.closed:
                raise ValueError(f"tlog {self.path} is closed")
            self._file.write(record)
            self.messages_written += 1
            if now - self._last_flush >= self._flush_interval_s:
                self._file.flush()
                self._last_flush = now

    __call__ = write  # so the writer itself can be a Connection.subscribe callback

    def flush(self) -> None:
        with self._lock:
            if not self._file.closed:
                self._file.flush()
                self._last_flush = self._clock()

    def close(self) -> None:
        with self._lock:
            if not self._file.closed:
                self._file.flush()
                self._file.close()

    @property
    def closed(self) -> bool:
        return self._file.closed

    def __enter__(self) -> TlogWriter:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()


@dataclass(frozen=True)
class TlogEntry:
    """One message read back from a .tlog: reception time (s since epoch), link id and the decoded message."""

    time_s: float
    link_id: int
    message: object


def read_tlog(path: str | Path) -> Iterator[TlogEntry]:
    """Replay a .tlog with pymavlink's reader (as MAVProxy's ``mavlogdump`` does), skipping undecodable data."""
    log = mavutil.mavlink_connection(str(path))
    try:
        while True:
            msg = log.recv_msg()
            if msg is None:
                return
            if msg.get_type() == "BAD_DATA":
                continue
            yield TlogEntry(time_s=msg._timestamp, link_id=getattr(msg, "_link", 0), message=msg)
    finally:
        log.close()


@dataclass(frozen=True)
class TlogRecord:
    """One record of a .tlog, not decoded: reception time (s since epoch), link id, the raw packet."""

    time_s: float
    link_id: int
    raw: bytes

    @property
    def v2(self) -> bool:
        return self.raw[0] == _V2_MAGIC

    @property
    def msg_id(self) -> int:
        return int.from_bytes(self.raw[7:10], "little") if self.v2 else self.raw[5]

    @property
    def system_id(self) -> int:
        return self.raw[5] if self.v2 else self.raw[3]

    @property
    def component_id(self) -> int:
        return self.raw[6] if self.v2 else self.raw[4]

    @property
    def payload(self) -> bytes:
        return self.raw[10 : 10 + self.raw[1]] if self.v2 else self.raw[6 : 6 + self.raw[1]]


_V1_MAGIC, _V2_MAGIC = 0xFE, 0xFD
_IFLAG_SIGNED = 0x01  # MAVLink 2 incompat flag: a 13-byte signature follows the CRC


def iter_records(path: str | Path) -> Iterator[TlogRecord]:
    """Walk a .tlog record by record from the packets' own lengths, decoding nothing (many times faster than
    ``read_tlog`` when only a few message types are wanted; check CRCs by decoding those). Stops at the end, at a
    record cut short (a file still being written, or killed mid-write), or at bytes that are not a MAVLink packet
    (``read_tlog`` resynchronises past those; this does not)."""
    with Path(path).open("rb") as f:
        while True:
            head = f.read(_TIMESTAMP.size + 3)
            if len(head) < _TIMESTAMP.size + 3:
                return
            (usec,) = _TIMESTAMP.unpack_from(head)
            magic, length, flags = head[8], head[9], head[10]
            if magic == _V1_MAGIC:
                total = length + 8
            elif magic == _V2_MAGIC:
                total = length + 12 + (13 if flags & _IFLAG_SIGNED else 0)
            else:
                return
            rest = f.read(total - 3)
            if len(rest) < total - 3:
                return
            yield TlogRecord((usec & ~_LINK_BITS) / 1e6, usec & _LINK_BITS, head[8:] + rest)


__all__ = ["TlogEntry", "TlogRecord", "TlogWriter", "iter_records", "read_tlog", "tlog_record"]
