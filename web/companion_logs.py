"""The companion's engagement logs uploaded to the shore (``stack boat logs push``): checked, kept as files, listed.

Each log is two files in the store's directory: ``sys<NNN>-<name>.csv`` and ``.json`` (its sidecar), ``<name>``
being the companion's own file name (``engagement-<UTC date-time>-<n>``). The id is that stem: a strict pattern,
checked before any lookup, so no id can name a path. A log is checked with the companion's own rules
(``usvcore.engagement_log``) before anything is written, and written to temporary files renamed into place, so a
listed log is always whole. Uploading the same log again changes nothing; a longer copy of a log (the companion was
still writing it at the first upload) replaces it; any other content under a known id is refused.
"""

from __future__ import annotations

import hashlib
import os
import re
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from usvcore.engagement_log import Columns, frame_of, parse_log, parse_meta, path_length_m, route_of

NAME = re.compile(r"engagement-\d{8}-\d{6}-\d{1,6}")
LOG_ID = re.compile(r"sys(?P<system_id>\d{3})-(?P<name>" + NAME.pattern + ")")


class LogConflict(ValueError):
    """Another log is stored under that id (not the same content, nor a shorter copy of it)."""


@dataclass(frozen=True)
class CompanionLog:
    """One stored log's summary. ``start``/``end``: first and last step's wall time (s since the epoch; None for a
    log without steps)."""

    id: str
    system_id: int
    name: str
    start: float | None
    end: float | None
    rows: int
    backend: str | None
    path_length_m: float
    size: int


@dataclass(frozen=True)
class Parsed:
    columns: Columns
    meta: dict[str, Any]
    route: list[tuple[float, float]]
    frame: tuple[float, float] | None


def check(csv_text: str, meta_text: str | None, name: str) -> Parsed:
    """The log's columns and sidecar, checked; ValueError naming the file and the line or field."""
    columns = parse_log(csv_text, f"{name}.csv")
    meta = {} if meta_text is None else parse_meta(meta_text, f"{name}.json")
    return Parsed(columns, meta, route_of(meta, f"{name}.json"), frame_of(meta, f"{name}.json"))


def _summary(log_id: str, parsed: Parsed, size: int) -> CompanionLog:
    match = LOG_ID.fullmatch(log_id)
    assert match is not None
    times = [float(t) for t in parsed.columns["wall_time_s"]]
    backend = parsed.meta.get("backend")
    return CompanionLog(id=log_id, system_id=int(match["system_id"]), name=match["name"],
                        start=min(times) if times else None, end=max(times) if times else None, rows=len(times),
                        backend=backend if isinstance(backend, str) else None,
                        path_length_m=path_length_m(parsed.route), size=size)  # fmt: skip


class CompanionLogStore:
    """The directory of uploaded logs (made at the first upload)."""

    def __init__(self, directory: Path) -> None:
        self.directory = Path(directory)
        self._lock = threading.Lock()
        self._cache: dict[str, tuple[tuple[int, int], CompanionLog]] = {}  # id -> ((mtime_ns, size), summary)

    def _paths(self, log_id: str) -> tuple[Path, Path]:
        return self.directory / f"{log_id}.csv", self.directory / f"{log_id}.json"

    def save(self, system_id: int, name: str, csv_text: str, meta_text: str | None) -> tuple[CompanionLog, bool]:
        """Check and keep a log; (its summary, whether anything was written). ValueError for a bad log or name,
        LogConflict for other content under its id."""
        if not 1 <= system_id <= 255:
            raise ValueError(f"system_id: {system_id} is not a MAVLink system id (1-255)")
        if NAME.fullmatch(name) is None:
            raise ValueError(f"file: {name!r} is not a companion log's name (engagement-YYYYMMDD-HHMMSS-N)")
        parsed = check(csv_text, meta_text, name)
        log_id = f"sys{system_id:03d}-{name}"
        csv_path, meta_path = self._paths(log_id)
        data = csv_text.encode("utf-8")
        meta_data = (meta_text or "{}").encode("utf-8")
        with self._lock:
            if csv_path.exists():
                old = csv_path.read_bytes()
                if old == data and meta_path.exists() and meta_path.read_bytes() == meta_data:
                    return _summary(log_id, parsed, len(data)), False
                if not data.startswith(old):
                    raise LogConflict(f"log_id: {log_id} is stored with other content (not a shorter copy of this "
                                      "one): rename the file to upload it")  # fmt: skip
            self.directory.mkdir(parents=True, exist_ok=True)
            for path, content in ((meta_path, meta_data), (csv_path, data)):  # the CSV last: it makes the log listed
                tmp = path.with_name(f".{path.name}.part")
                tmp.write_bytes(content)
                os.replace(tmp, path)
            self._cache.pop(log_id, None)
        return _summary(log_id, parsed, len(data)), True

    def holds(self, system_id: int, name: str, csv_sha256: str) -> bool:
        """Whether this log is kept with exactly this CSV (its SHA-256): fetching it again would change nothing."""
        if NAME.fullmatch(name) is None:
            return False
        try:
            data = self._paths(f"sys{system_id:03d}-{name}")[0].read_bytes()
        except FileNotFoundError:
            return False
        return hashlib.sha256(data).hexdigest() == csv_sha256

    def _load(self, log_id: str) -> Parsed | None:
        csv_path, meta_path = self._paths(log_id)
        try:
            csv_text = csv_path.read_text(encoding="utf-8")
            meta_text = meta_path.read_text(encoding="utf-8") if meta_path.exists() else None
        except FileNotFoundError:
            return None
        return check(csv_text, meta_text, log_id)

    def list_logs(self) -> list[CompanionLog]:
        """Every log kept, oldest first (by first step; files of other names are left alone and not listed)."""
        out = []
        for path in sorted(self.directory.glob("sys*-engagement-*.csv")) if self.directory.is_dir() else ():
            log_id = path.stem
            if LOG_ID.fullmatch(log_id) is None:
                continue
            try:
                stat = path.stat()
            except FileNotFoundError:
                continue
            key = (stat.st_mtime_ns, stat.st_size)
            cached = self._cache.get(log_id)
            if cached is None or cached[0] != key:
                try:
                    parsed = self._load(log_id)
                except ValueError:  # changed on disk by hand: not a log any more
                    continue
                if parsed is None:
                    continue
                cached = (key, _summary(log_id, parsed, stat.st_size))
                self._cache[log_id] = cached
            out.append(cached[1])
        return sorted(out, key=lambda log: (log.start is None, log.start or 0.0, log.id))

    def find(self, log_id: str) -> tuple[CompanionLog, Parsed] | None:
        """The log with this id and its contents, or None (an id not of the pattern is never looked up)."""
        if LOG_ID.fullmatch(log_id) is None:
            return None
        try:
            parsed = self._load(log_id)
        except ValueError:
            return None
        if parsed is None:
            return None
        return _summary(log_id, parsed, self._paths(log_id)[0].stat().st_size), parsed


def overlapping(log: CompanionLog, trips: list[tuple[str, int, float | None, float]]) -> str | None:
    """The trip (id, system_id, start, end) of the same boat that overlaps the log longest in time, or None."""
    if log.start is None or log.end is None:
        return None
    best, best_s = None, -1.0
    for trip_id, system_id, start, end in trips:
        if system_id != log.system_id or start is None or start > log.end or log.start > end:
            continue
        shared = min(end, log.end) - max(start, log.start)
        if shared > best_s:
            best, best_s = trip_id, shared
    return best


__all__ = ["LOG_ID", "NAME", "CompanionLog", "CompanionLogStore", "LogConflict", "Parsed", "check", "overlapping"]
