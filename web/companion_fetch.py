"""The companion's engagement logs fetched over the boat's MAVLink link into the companion-log store
(``web.companion_logs``), when the boat has a network: the shore app's link reaches the companion (component 191)
through the flight controller, which routes it as ArduPilot does; signed like everything else on it.

One job per boat at a time, in a thread of its own. It lists the companion's logs (LOG_REQUEST_LIST), reads the first
bytes of each (``gcs.log_download``): the bundle's header (``usvcore.engagement_bundle``) names the log and its
CSV's SHA-256, so a log the store already holds with that CSV is not fetched again (idempotent). The others are read
whole, their lengths and digests checked, then checked and kept by the store as an upload would be (written whole
or not at all). A log whose transfer failed keeps its bytes received (one per boat, in memory): the next fetch goes
on from there (resumable). A bad or cut transfer is refused and nothing of it is stored.
"""

from __future__ import annotations

import contextlib
import threading
import time
from dataclasses import asdict, dataclass, field
from typing import Any

from gcs.connection import Connection
from gcs.errors import GcsError, LogDownloadError
from gcs.log_download import CHUNK, LogClient, LogEntry, LogTimeouts
from usvcore.companion_contract import COMPONENT_ID
from usvcore.engagement_bundle import parse_header, unpack
from web.companion_logs import CompanionLogStore, LogConflict

#: the first read of each log: whole LOG_DATAs that hold any header (usvcore.engagement_bundle.HEADER_MAX)
HEAD_BYTES = 3 * CHUNK


class FetchBusy(RuntimeError):
    """A fetch from this boat is running already."""


@dataclass
class FetchJob:
    id: int
    system_id: int
    state: str = "running"  # running, done (every log fetched or already here), failed
    listed: int = 0
    fetched: list[str] = field(default_factory=list)  # names stored by this job
    already: list[str] = field(default_factory=list)  # held already with the same CSV
    failed: list[str] = field(default_factory=list)  # "name or log id: why"
    current: str | None = None
    bytes_done: int = 0  # of the log being read
    bytes_total: int = 0
    error: str | None = None  # what stopped the job (no answer to the listing, the link)
    started_at: float = field(default_factory=time.time)
    ended_at: float | None = None
    requests: int = 0  # LOG_REQUEST_* sent: more than the windows means retries after loss
    bytes_requested: int = 0  # by LOG_REQUEST_DATA: less than the logs' sizes when a fetch went on from a cut one

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


class CompanionLogFetcher:
    def __init__(self, store: CompanionLogStore, timeouts: LogTimeouts | None = None) -> None:
        self.store = store
        self.timeouts = timeouts or LogTimeouts()
        self._lock = threading.Lock()
        self._jobs: dict[int, FetchJob] = {}
        self._partial: dict[int, tuple[tuple[str, str], dict[int, bytes]]] = {}  # boat -> ((name, sha), chunks)
        self._next_id = 1

    def job(self, system_id: int) -> FetchJob | None:
        return self._jobs.get(system_id)

    def start(self, conn: Connection, system_id: int) -> FetchJob:
        """Start fetching from ``system_id``'s companion on ``conn``. FetchBusy when a fetch is running."""
        with self._lock:
            running = self._jobs.get(system_id)
            if running is not None and running.state == "running":
                raise FetchBusy(f"a fetch from boat {system_id} is running (job {running.id})")
            job = FetchJob(self._next_id, system_id)
            self._next_id += 1
            self._jobs[system_id] = job
        threading.Thread(target=self._run, args=(job, conn), name=f"companion-log-fetch-{system_id}",
                         daemon=True).start()  # fmt: skip
        return job

    def _run(self, job: FetchJob, conn: Connection) -> None:
        client = LogClient(conn, job.system_id, COMPONENT_ID, timeouts=self.timeouts)
        try:
            entries = client.list_logs()
            job.listed = len(entries)
            for entry in entries:
                self._one(client, job, entry)
                job.requests, job.bytes_requested = client.requests, client.requested_bytes
        except GcsError as exc:  # no answer to the listing, or the link itself: the job ends here
            job.error = str(exc)
        finally:
            with contextlib.suppress(GcsError):  # the link gone: nothing to tell the companion
                client.end()
            job.requests, job.bytes_requested, job.current = client.requests, client.requested_bytes, None
            job.state = "failed" if job.error or job.failed else "done"
            job.ended_at = time.time()

    def _one(self, client: LogClient, job: FetchJob, entry: LogEntry) -> None:
        job.current, job.bytes_done, job.bytes_total = f"log {entry.id}", 0, entry.size
        chunks: dict[int, bytes] = {}
        try:
            header = parse_header(client.read(entry.id, min(entry.size, HEAD_BYTES), chunks=chunks))
        except (LogDownloadError, ValueError) as exc:
            job.failed.append(f"log {entry.id}: {exc}")
            return
        job.current, job.bytes_total = header.name, header.total_bytes
        if self.store.holds(job.system_id, header.name, header.csv_sha256):
            job.already.append(header.name)
            return
        key = (header.name, header.csv_sha256)
        partial = self._partial.get(job.system_id)
        if partial is not None and partial[0] == key:
            chunks = {**partial[1], **chunks}  # resumed: what an earlier fetch got is not asked for again

        def progress(done: int, total: int) -> None:
            job.bytes_done = min(done, total)

        try:
            data = client.read(entry.id, header.total_bytes, chunks=chunks, progress=progress)
        except LogDownloadError as exc:
            self._partial[job.system_id] = (key, chunks)
            job.failed.append(f"{header.name}: {exc} (the next fetch goes on from {len(chunks) * CHUNK} bytes)")
            return
        self._partial.pop(job.system_id, None)
        try:
            _header, csv, sidecar = unpack(data)
            self.store.save(job.system_id, header.name, csv.decode("utf-8"),
                            None if sidecar is None else sidecar.decode("utf-8"))  # fmt: skip
        except UnicodeDecodeError as exc:
            job.failed.append(f"{header.name}: not UTF-8 text (byte {exc.start}): not stored")
            return
        except (ValueError, LogConflict) as exc:
            job.failed.append(f"{header.name}: {exc}: not stored")
            return
        job.bytes_done = header.total_bytes
        job.fetched.append(header.name)


__all__ = ["HEAD_BYTES", "CompanionLogFetcher", "FetchBusy", "FetchJob"]
