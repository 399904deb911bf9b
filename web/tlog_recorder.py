"""Recording every boat's link as a .tlog (``gcs.tlog``'s format: MAVProxy, QGC, Mission Planner and pymavlink read
it): one file per boat (system id) and app session, in the state directory, rotated past ``rotate_bytes``, the
oldest files removed while all of them together are over ``keep_bytes``.

Threads: the link's receive thread only stamps each message (wall clock at reception) and puts its raw bytes on a
bounded queue (``put_nowait``: a full queue drops the message and counts it, it never waits); one writer thread of
its own takes them off, writes, rotates, prunes, and flushes every ``flush_s`` (so a SIGKILL loses at most the last
``flush_s`` of messages). Nothing here touches the emergency stop, the database or the event loop.

A log's id is its file name without ``.tlog``, ``<session>-sys<NNN>-<part>``, where the session is the app's start
time in UTC and 6 random hex digits (``20260115T093000Z-3fa9c1-sys001-000``): ids come in only through
``LOG_ID``'s strict pattern and are then looked up among the files listed, so no id names a path of its own.
"""

from __future__ import annotations

import contextlib
import logging
import queue
import re
import secrets
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

from gcs.connection import Connection, Message
from gcs.tlog import TlogWriter

_log = logging.getLogger(__name__)

#: a log id: session time, session nonce, system id, part
LOG_ID = re.compile(r"(?P<session>[0-9]{8}T[0-9]{6}Z-[0-9a-f]{6})-sys(?P<system_id>[0-9]{3})-(?P<part>[0-9]{3,6})")
SUFFIX = ".tlog"
QUEUE_MESSAGES = 20_000  # about a minute of ten boats at full rate
FLUSH_S = 1.0
REOPEN_AFTER_S = 5.0  # after a write error (disk full, folder gone), the next try to open a file


@dataclass(frozen=True)
class LogFile:
    """One .tlog on disk. ``start``/``end``: first message's and last flushed write's wall time (s since the epoch);
    ``size``: bytes readable now (for the file being written, up to its last flush: whole records only)."""

    id: str
    path: Path
    system_id: int
    session: str
    part: int
    start: float | None
    end: float
    size: int
    recording: bool


def parse_id(log_id: str) -> re.Match[str] | None:
    return LOG_ID.fullmatch(log_id)


@dataclass
class _Open:
    writer: TlogWriter
    log_id: str
    part: int
    written: int = 0  # bytes handed to the writer
    flushed: int = 0  # bytes on disk (a whole number of records)
    first_t: float | None = None
    last_t: float | None = None


class TlogRecorder:
    """Writes every attached boat's messages to its own .tlog in ``directory`` (made if missing).

    ``error`` holds the last problem writing (None while all is well); ``dropped`` counts messages a full queue
    turned away. ``close()`` writes what is queued, flushes and closes every file."""

    def __init__(self, directory: Path, *, rotate_bytes: int, keep_bytes: int, flush_s: float = FLUSH_S,
                 queue_messages: int = QUEUE_MESSAGES, clock: Callable[[], float] = time.time) -> None:  # fmt: skip
        if rotate_bytes <= 0 or keep_bytes <= 0:
            raise ValueError(f"rotate_bytes and keep_bytes must be > 0, got {rotate_bytes}, {keep_bytes}")
        self.directory = Path(directory)
        self.rotate_bytes = rotate_bytes
        self.keep_bytes = keep_bytes
        self.flush_s = flush_s
        self._clock = clock
        started = datetime.fromtimestamp(clock(), UTC)
        self.session = f"{started:%Y%m%dT%H%M%SZ}-{secrets.token_hex(3)}"
        self.error: str | None = None
        self.dropped = 0
        # messages (system id, time, raw), flush markers (set once flushed), None: the end
        self._queue: queue.Queue[tuple[int, float, bytes] | threading.Event | None] = queue.Queue(queue_messages)
        self._open: dict[int, _Open] = {}
        self._parts: dict[int, int] = {}
        self._retry_at: dict[int, float] = {}
        self._lock = threading.Lock()  # guards _open's figures for the readers (list_logs)
        self._closed = threading.Event()
        try:
            self.directory.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            self.error = f"tlog directory {self.directory}: {exc}"
            _log.error("%s", self.error)
        self._thread = threading.Thread(target=self._run, name="tlog writer", daemon=True)
        self._thread.start()

    # --- receive side (the link's receive thread: quick, never waits) -------------------------------------------
    def attach(self, conn: Connection, system_id: int) -> Callable[[], None]:
        """Record what ``system_id`` (its flight controller and companion) sends on ``conn``; returns the detach."""
        if not 1 <= system_id <= 255:
            raise ValueError(f"system_id must be 1..255, got {system_id}")

        def on_message(msg: Message) -> None:
            if msg.get_srcSystem() == system_id:
                self.put(system_id, msg.get_msgbuf())

        return conn.subscribe(on_message)

    def put(self, system_id: int, raw: bytes | bytearray, time_s: float | None = None) -> None:
        """Queue one raw MAVLink packet of ``system_id``, stamped now (or ``time_s``); dropped if the queue is full."""
        if self._closed.is_set() or not raw:
            return
        try:
            self._queue.put_nowait((system_id, self._clock() if time_s is None else time_s, bytes(raw)))
        except queue.Full:
            self.dropped += 1

    # --- reading (any thread) ----------------------------------------------------------------------------------
    def list_logs(self) -> list[LogFile]:
        """Every log in the directory, oldest first (files of other names are left alone and not listed)."""
        with self._lock:
            active = {o.log_id: (o.flushed, o.first_t, o.last_t) for o in self._open.values()}
        out = []
        for path in sorted(self._files()):
            match = parse_id(path.stem)
            assert match is not None  # _files lists only these
            try:
                stat = path.stat()
            except OSError:
                continue  # removed (retention) since the listing
            if path.stem in active:
                size, first, last = active[path.stem]
                start, end, recording = first, last if last is not None else stat.st_mtime, True
            else:
                size, start, end, recording = stat.st_size, _first_stamp(path), stat.st_mtime, False
            out.append(LogFile(path.stem, path, int(match["system_id"]), match["session"], int(match["part"]),
                               start, end, size, recording))  # fmt: skip
        return out

    def find(self, log_id: str) -> LogFile | None:
        """The log with this id, or None (an id not of the pattern is never looked up on disk)."""
        if parse_id(log_id) is None:
            return None
        return next((log for log in self.list_logs() if log.id == log_id), None)

    def flush_now(self, timeout_s: float = 5.0) -> bool:
        """Wait until everything queued so far is written and flushed; False if not done within ``timeout_s``."""
        done = threading.Event()
        try:
            self._queue.put(done, timeout=timeout_s)  # the writer flushes and sets it when it gets there
        except queue.Full:
            return False
        return done.wait(timeout_s)

    def close(self, timeout_s: float = 5.0) -> None:
        if self._closed.is_set():
            return
        self._closed.set()
        with contextlib.suppress(queue.Full):
            self._queue.put(None, timeout=timeout_s)
        self._thread.join(timeout_s)

    # --- the writer thread --------------------------------------------------------------------------------------
    def _run(self) -> None:
        last_flush = time.monotonic()
        while True:
            try:
                item = self._queue.get(timeout=self.flush_s)
            except queue.Empty:
                if self._closed.is_set():
                    break  # close() could not queue its end marker
                item = threading.Event()  # nothing came: flush now
            if item is None:
                break
            if isinstance(item, tuple):
                self._write(*item)
            if isinstance(item, threading.Event) or time.monotonic() - last_flush >= self.flush_s:
                self._flush_all()
                last_flush = time.monotonic()
                if isinstance(item, threading.Event):
                    item.set()
        self._flush_all()
        with self._lock:
            for o in self._open.values():
                with contextlib.suppress(OSError):
                    o.writer.close()
            self._open.clear()

    def _write(self, system_id: int, time_s: float, raw: bytes) -> None:
        o = self._open.get(system_id)
        if o is not None and o.written > 0 and o.written + 8 + len(raw) > self.rotate_bytes:
            self._close_one(system_id)
            o = None
        if o is None:
            o = self._start(system_id)
            if o is None:
                return
        try:
            o.writer.write_raw(raw, time_s)
        except (OSError, ValueError) as exc:
            self._failed(system_id, f"writing {o.writer.path}: {exc}")
            return
        with self._lock:
            o.written += 8 + len(raw)
            o.first_t = time_s if o.first_t is None else o.first_t
            o.last_t = time_s

    def _start(self, system_id: int) -> _Open | None:
        if time.monotonic() < self._retry_at.get(system_id, 0.0):
            return None
        part = self._parts.get(system_id, -1) + 1
        log_id = f"{self.session}-sys{system_id:03d}-{part:03d}"
        path = self.directory / (log_id + SUFFIX)
        try:
            self.directory.mkdir(parents=True, exist_ok=True)
            writer = TlogWriter(path, flush_interval_s=self.flush_s)
        except OSError as exc:
            self._failed(system_id, f"opening {path}: {exc}")
            return None
        self._parts[system_id] = part
        o = _Open(writer, log_id, part)
        with self._lock:
            self._open[system_id] = o
        self._prune()
        return o

    def _close_one(self, system_id: int) -> None:
        with self._lock:
            o = self._open.pop(system_id, None)
        if o is not None:
            with contextlib.suppress(OSError):
                o.writer.close()

    def _failed(self, system_id: int, problem: str) -> None:
        self.error = f"{problem} (recording of vehicle {system_id} paused {REOPEN_AFTER_S:.0f} s)"
        _log.error("tlog: %s", self.error)
        self._close_one(system_id)
        self._retry_at[system_id] = time.monotonic() + REOPEN_AFTER_S

    def _flush_all(self) -> None:
        for system_id, o in list(self._open.items()):
            try:
                o.writer.flush()
            except OSError as exc:
                self._failed(system_id, f"flushing {o.writer.path}: {exc}")
                continue
            with self._lock:
                o.flushed = o.written

    def _prune(self) -> None:
        """Remove the oldest logs while they and a full ``rotate_bytes`` for each file being written (so the files
        open now may grow to their rotation) are over ``keep_bytes``. A file being written is never removed."""
        with self._lock:
            writing = {o.writer.path for o in self._open.values()}
        closed = []
        for path in sorted(self._files()):
            if path not in writing:
                with contextlib.suppress(OSError):
                    closed.append((path, path.stat().st_size))
        total = sum(size for _, size in closed) + len(writing) * self.rotate_bytes
        for path, size in closed:
            if total <= self.keep_bytes:
                break
            try:
                path.unlink()
                total -= size
                _log.info("tlog: removed %s (all logs over %d bytes)", path.name, self.keep_bytes)
            except OSError as exc:
                self.error = f"removing {path} for the retention limit: {exc}"

    def _files(self) -> list[Path]:
        try:
            return [p for p in self.directory.iterdir()
                    if p.suffix == SUFFIX and parse_id(p.stem) is not None and p.is_file()]  # fmt: skip
        except OSError:
            return []


def _first_stamp(path: Path) -> float | None:
    """The first record's time (s since the epoch), or None for an empty file."""
    try:
        with path.open("rb") as f:
            head = f.read(8)
    except OSError:
        return None
    if len(head) < 8:
        return None
    return (int.from_bytes(head, "big") & ~0x3) / 1e6


__all__ = ["LOG_ID", "LogFile", "TlogRecorder", "parse_id"]
