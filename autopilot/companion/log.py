"""One CSV per engagement: every control step (time, position, errors, estimates, command, solver status, latency),
with a JSON sidecar holding the path and the settings it was flown with (``plot`` draws both).

Files are ``<log_dir>/engagement-<UTC date-time>-<n>.csv`` and ``.json``; rows are flushed as they are written, so a
companion that dies mid-mission leaves a readable log. A thread of the log's own writes them: a write to a busy disk
can block for a tenth of a second, which the control thread, handing the row over, never waits for (the
telemetry -> command latency, ``benchmarks/bench_companion_pinned.py``).
"""

from __future__ import annotations

import contextlib
import csv
import json
import queue
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

from usvcore.engagement_log import COLUMNS, TIME_COLUMNS, Columns, parse_log, parse_meta


@dataclass(frozen=True)
class StepRecord:
    """One logged control step (SI units except where the column name says degrees; ``command`` in the back-end's
    unit: rudder degrees or yaw-rate degrees per second)."""

    wall_time_s: float
    fc_time_s: float
    north_m: float
    east_m: float
    heading_deg: float
    yaw_rate_deg_s: float
    speed_m_s: float
    target_index: int
    target_seq: int
    cross_track_m: float
    heading_error_deg: float
    disturbance: float
    drift_m_s: float
    command: float
    status: str
    fallback: bool
    latency_ms: float

    def row(self) -> list[Any]:
        out: list[Any] = []
        for name in COLUMNS:
            value = getattr(self, name)
            if name in TIME_COLUMNS:  # seconds since 1970 or since boot: six significant digits would lose them
                out.append(f"{value:.6f}")
            else:
                out.append(f"{value:.6g}" if isinstance(value, float) else int(value) if isinstance(value, bool)
                           else value)  # fmt: skip
        return out


class EngagementLog:
    """Open for one engagement, ``write`` each step, ``close`` at the end (idempotent)."""

    def __init__(self, log_dir: str | Path, meta: dict[str, Any]) -> None:
        directory = Path(log_dir)
        directory.mkdir(parents=True, exist_ok=True)
        stamp = time.strftime("%Y%m%d-%H%M%S", time.gmtime())
        n = 0
        while (directory / f"engagement-{stamp}-{n}.csv").exists():
            n += 1
        self.path = directory / f"engagement-{stamp}-{n}.csv"
        self.meta_path = self.path.with_suffix(".json")
        self.meta_path.write_text(json.dumps(meta, indent=1) + "\n", encoding="utf-8")
        self._file: IO[str] | None = self.path.open("w", newline="", encoding="utf-8")
        self._writer = csv.writer(self._file)
        self._writer.writerow(COLUMNS)
        self._file.flush()
        self.rows = 0
        self._failed: OSError | ValueError | None = None  # what the log's thread could not write (raised to the caller)
        # a row, an Event (set once everything before it is on disk: flush), or None (the last one)
        self._rows: queue.SimpleQueue[list[Any] | threading.Event | None] = queue.SimpleQueue()
        self._thread = threading.Thread(target=self._write_rows, args=(self._file,), name="engagement-log",
                                        daemon=True)  # fmt: skip
        self._thread.start()

    def write(self, record: StepRecord) -> None:
        """Hand one step's row to the log's thread (never blocks on the disk); raises what a failed write raised."""
        if self._file is None:
            return
        if self._failed is not None:
            raise self._failed
        self._rows.put(record.row())
        self.rows += 1

    def flush(self, timeout_s: float = 5.0) -> bool:
        """Wait (bounded) until every row written so far is in the file, for a reader of the open log; whether it is."""
        if self._file is None:
            return True
        written = threading.Event()
        self._rows.put(written)
        return written.wait(timeout_s)

    def close(self) -> None:
        """Write what is left, close the file (the log is complete when this returns)."""
        if self._file is not None:
            self._rows.put(None)
            self._thread.join()
            self._file.close()
            self._file = None

    def _write_rows(self, file: IO[str]) -> None:
        while True:
            row = self._rows.get()
            if row is None or isinstance(row, threading.Event):
                with contextlib.suppress(OSError, ValueError):
                    file.flush()
                if row is None:
                    return
                row.set()
                continue
            if self._failed is not None:
                continue  # the disk refused: the rows left are dropped, write() says so to the control thread
            try:
                self._writer.writerow(row)
                if self._rows.empty():  # flushed once what is waiting is written: a dying companion leaves it readable
                    file.flush()
            except (OSError, ValueError) as exc:  # ValueError: the file was closed under it
                self._failed = exc


def read_log(path: str | Path) -> tuple[Columns, dict[str, Any]]:
    """The columns of a log (numbers as floats, ``status`` as text) and its sidecar's metadata ({} if missing).

    Raises ValueError naming the file and line for a file that is not a companion log (``usvcore.engagement_log``)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"cannot read log {str(path)!r}: {getattr(exc, 'strerror', None) or exc}") from None
    columns = parse_log(text, str(path))
    meta_path = path.with_suffix(".json")
    meta: dict[str, Any] = {}
    if meta_path.exists():
        try:
            meta_text = meta_path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise ValueError(f"{meta_path}: not readable JSON: {exc}") from None
        meta = parse_meta(meta_text, str(meta_path))
    return columns, meta


__all__ = ["COLUMNS", "EngagementLog", "StepRecord", "read_log"]
