"""The companion's engagement logs served over its MAVLink link, as ArduPilot serves its dataflash logs: a ground
station's LOG_REQUEST_LIST (addressed to this system, component 191) is answered with a LOG_ENTRY per log, its
LOG_REQUEST_DATA with LOG_DATA packets of the log's bytes, LOG_REQUEST_END ends the transfer.

Each log is served as one bundle (``usvcore.engagement_bundle``: a header with the CSV's and sidecar's lengths and
SHA-256, the CSV, the sidecar), so the shore can refuse a transfer that does not add up. Log ids are 1..N in file-name
order (oldest first: the names hold the UTC date-time) at the last listing, the newest ``MAX_LOGS`` only. A LOG_ENTRY's
size is the bundle's from the files' sizes (no file is read to list them); the bytes are a snapshot taken when first
asked for (a log still being written is cut at its last whole line, so its header, not its LOG_ENTRY, gives its size)
and kept while the ground station fetches it, so they do not change under a transfer.

Bounds: a request's answer is at most ``MAX_REQUEST_BYTES`` (the ground station asks again for what it still needs),
requests beyond ``MAX_QUEUED`` waiting are dropped (it asks again), and nothing is served while engaged: the link's
bandwidth is the control loop's then (a STATUSTEXT says so, at most every ``REFUSAL_PERIOD_S``). The work is done on a
thread of its own, never on the connection's receive thread.
"""

from __future__ import annotations

import calendar
import contextlib
import queue
import re
import threading
import time
from collections import OrderedDict
from collections.abc import Callable
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.connection import Connection, Message
from gcs.errors import GcsError
from gcs.log_download import CHUNK
from usvcore.companion_contract import COMPONENT_ID
from usvcore.engagement_bundle import bundle_size, pack

MAX_LOGS = 500
MAX_REQUEST_BYTES = CHUNK * 128
MAX_QUEUED = 64
#: bundles kept (the one being fetched and a few more)
CACHED = 4
REFUSAL_PERIOD_S = 5.0
_NAME = re.compile(r"engagement-(?P<stamp>\d{8}-\d{6})-\d{1,6}")
_TYPES = ("LOG_REQUEST_LIST", "LOG_REQUEST_DATA", "LOG_REQUEST_END")


def snapshot(csv_path: Path) -> bytes:
    """The log's bundle now: the CSV up to its last whole line, the sidecar if there is one. OSError if unreadable."""
    csv = csv_path.read_bytes()
    csv = csv[: csv.rfind(b"\n") + 1]  # a row being written is left for the next fetch
    meta_path = csv_path.with_suffix(".json")
    try:
        meta: bytes | None = meta_path.read_bytes()
    except FileNotFoundError:
        meta = None
    return pack(csv_path.stem, csv, meta)


def _time_utc(name: str) -> int:
    match = _NAME.fullmatch(name)
    assert match is not None
    return calendar.timegm(time.strptime(match["stamp"], "%Y%m%d-%H%M%S"))


class LogServer:
    """Answers the log requests addressed to ``(system_id, 191)`` on ``conn`` from ``log_dir``'s logs."""

    def __init__(self, conn: Connection, system_id: int, log_dir: str | Path, *, busy: Callable[[], bool],
                 tell: Callable[[str], None]) -> None:  # fmt: skip
        self.conn = conn
        self.system_id = system_id
        self.log_dir = Path(log_dir)
        self._busy = busy
        self._tell = tell
        self._requests: queue.Queue[Message | None] = queue.Queue(maxsize=MAX_QUEUED)
        self._listed: list[Path] = []
        self._bundles: OrderedDict[int, bytes] = OrderedDict()
        self._refused_at = -REFUSAL_PERIOD_S
        self.served_bytes = 0
        self.dropped = 0
        self._thread = threading.Thread(target=self._work, name="companion-log-server", daemon=True)
        self._thread.start()
        self._unsubscribe = conn.subscribe(self._on_message, _TYPES)

    def close(self) -> None:
        self._unsubscribe()
        with contextlib.suppress(queue.Full):
            self._requests.put_nowait(None)
        self._thread.join(2.0)

    def _on_message(self, msg: Message) -> None:  # the receive thread: file it, nothing more
        if (msg.target_system, msg.target_component) != (self.system_id, COMPONENT_ID):
            return
        try:
            self._requests.put_nowait(msg)
        except queue.Full:
            self.dropped += 1

    def _work(self) -> None:
        while (msg := self._requests.get()) is not None:
            if self._busy():
                now = time.monotonic()
                if now - self._refused_at >= REFUSAL_PERIOD_S:
                    self._refused_at = now
                    self._tell("logs are not sent while engaged: fetch them after the run")
                continue
            kind = msg.get_type()
            try:
                if kind == "LOG_REQUEST_LIST":
                    self._list(int(msg.start), int(msg.end))
                elif kind == "LOG_REQUEST_DATA":
                    self._data(int(msg.id), int(msg.ofs), int(msg.count))
                else:
                    self._bundles.clear()
            except OSError as exc:  # a file gone or unreadable: said, the server goes on
                self._tell(f"log download: {exc.strerror or exc}")
            except GcsError:  # the link closing under us: nothing to answer on
                return

    def _logs(self) -> list[Path]:
        if not self.log_dir.is_dir():
            return []
        paths = sorted(p for p in self.log_dir.glob("engagement-*.csv") if _NAME.fullmatch(p.stem))
        return paths[-MAX_LOGS:]

    def _list(self, start: int, end: int) -> None:
        self._listed = self._logs()
        self._bundles.clear()  # a new listing: the next fetch takes fresh snapshots
        count = len(self._listed)
        if count == 0:
            self.conn.send(mavlink.MAVLink_log_entry_message(0, 0, 0, 0, 0))  # ArduPilot's answer: no logs
            return
        for log_id in range(max(1, start), min(count, end) + 1):
            path = self._listed[log_id - 1]
            meta = path.with_suffix(".json")
            size = bundle_size(path.stem, path.stat().st_size, meta.stat().st_size if meta.exists() else None)
            self.conn.send(mavlink.MAVLink_log_entry_message(log_id, count, count, _time_utc(path.stem), size))

    def _bundle(self, log_id: int) -> bytes:
        bundle = self._bundles.get(log_id)
        if bundle is None:
            bundle = snapshot(self._listed[log_id - 1])
            self._bundles[log_id] = bundle
            while len(self._bundles) > CACHED:
                self._bundles.popitem(last=False)
        self._bundles.move_to_end(log_id)
        return bundle

    def _data(self, log_id: int, ofs: int, count: int) -> None:
        if not self._listed:
            self._listed = self._logs()
        if not 1 <= log_id <= len(self._listed):
            self.conn.send(mavlink.MAVLink_log_data_message(log_id, ofs, 0, bytes(CHUNK)))  # nothing there
            return
        bundle = self._bundle(log_id)
        end = min(len(bundle), ofs + min(count, MAX_REQUEST_BYTES))
        if ofs >= end:  # past the end: an empty LOG_DATA says so (as ArduPilot)
            self.conn.send(mavlink.MAVLink_log_data_message(log_id, ofs, 0, bytes(CHUNK)))
            return
        for at in range(ofs, end, CHUNK):
            piece = bundle[at : min(end, at + CHUNK)]
            self.conn.send(mavlink.MAVLink_log_data_message(log_id, at, len(piece), piece.ljust(CHUNK, b"\0")))
            self.served_bytes += len(piece)


__all__ = ["MAX_LOGS", "MAX_REQUEST_BYTES", "LogServer", "snapshot"]
