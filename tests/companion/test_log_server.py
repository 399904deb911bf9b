"""The companion's log server and the ground's log client alone, on two real MAVLink connections over UDP: the logs
listed and read back byte for byte; a log still being written served up to its last whole line, its header giving
its size; nothing served while engaged (the crew told why); no logs, an unknown log and a read past a log's end are
clear answers, not waits without end."""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Iterator
from pathlib import Path

import pytest

from autopilot.companion.log_server import LogServer
from gcs.connection import Connection
from gcs.errors import LogDownloadError
from gcs.log_download import CHUNK, LogClient, LogTimeouts
from sim.process import free_udp_port
from usvcore.companion_contract import COMPONENT_ID
from usvcore.engagement_bundle import parse_header, unpack

FAST = LogTimeouts(reply_s=0.3, attempts=3)


@contextlib.contextmanager
def pair(log_dir: Path, busy: threading.Event) -> Iterator[tuple[LogClient, LogServer, list[str]]]:
    port = free_udp_port()
    told: list[str] = []
    with Connection(f"udpin:127.0.0.1:{port}", source_system=1, source_component=COMPONENT_ID) as boat, \
            Connection(f"udpout:127.0.0.1:{port}") as ground:  # fmt: skip
        server = LogServer(boat, 1, log_dir, busy=busy.is_set, tell=told.append)
        heard = threading.Event()  # the ground's HEARTBEAT: the boat's udpin knows where to answer
        unsubscribe = boat.subscribe(lambda _msg: heard.set(), ("HEARTBEAT",))
        try:
            assert heard.wait(10.0), "the ground's HEARTBEAT"
            unsubscribe()
            yield LogClient(ground, 1, COMPONENT_ID, timeouts=FAST), server, told
        finally:
            server.close()


def write(log_dir: Path, name: str, rows: int, *, tail: bytes = b"", sidecar: bool = True) -> bytes:
    log_dir.mkdir(parents=True, exist_ok=True)
    csv = b"wall_time_s,x\n" + b"".join(b"%d.5,%d\n" % (k, k * k) for k in range(rows)) + tail
    (log_dir / f"{name}.csv").write_bytes(csv)
    if sidecar:
        (log_dir / f"{name}.json").write_text('{"backend": "steering"}\n', encoding="utf-8")
    return csv


def test_listed_read_whole_and_a_log_being_written_up_to_its_last_line(tmp_path: Path):
    logs = tmp_path / "logs"
    first = write(logs, "engagement-20260115-093000-0", 3000)
    growing = write(logs, "engagement-20260115-100000-0", 40, tail=b"41.5,16", sidecar=False)  # a row half written
    (logs / "notes.csv").write_text("not a log\n")
    busy = threading.Event()
    with pair(logs, busy) as (client, server, told):
        entries = client.list_logs()
        assert [(e.id, e.num_logs) for e in entries] == [(1, 2), (2, 2)]
        assert entries[0].time_utc == 1768469400  # 2026-01-15 09:30:00 UTC, from the name
        _header, csv, meta = unpack(client.read(1, entries[0].size))
        assert csv == first and meta == b'{"backend": "steering"}\n'
        header = parse_header(client.read(2, 3 * CHUNK))
        assert header.total_bytes < entries[1].size  # listed by the file's size; served up to its last whole line
        _header, csv, meta = unpack(client.read(2, header.total_bytes))
        assert csv == growing[: growing.rfind(b"\n") + 1] and meta is None
        with pytest.raises(LogDownloadError, match=r"log 2: \d+ bytes at \d+, 90 expected \(the log is shorter\)"):
            client.read(2, header.total_bytes + 10 * CHUNK)
        with pytest.raises(LogDownloadError, match=r"log 7: the vehicle says it ends at byte 0"):
            client.read(7, 100)  # no such log
        client.end()
        assert server.served_bytes >= entries[0].size and not told

        busy.set()  # engaged: nothing goes out, and the crew hears why (once in REFUSAL_PERIOD_S)
        with pytest.raises(LogDownloadError, match=r"no LOG_ENTRY from 1/191 after 3 LOG_REQUEST_LISTs"):
            client.list_logs()
        assert told == ["logs are not sent while engaged: fetch them after the run"]


def test_no_logs_is_an_empty_list(tmp_path: Path):
    with pair(tmp_path / "none", threading.Event()) as (client, _server, _told):
        assert client.list_logs() == []


def test_timeouts_are_checked():
    with pytest.raises(ValueError, match="window_bytes must be a multiple of 90"):
        LogTimeouts(window_bytes=100)
    with pytest.raises(ValueError, match="attempts"):
        LogTimeouts(attempts=0)
