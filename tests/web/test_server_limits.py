"""Connection limits against a real ``python -m web``: idle and trickling sockets are closed, the app holds no more
connections than its budget, so under a small descriptor limit a flood of idle sockets leaves the emergency stop's
listener reachable and the log quiet; the soft descriptor limit is raised to the hard one at start."""

from __future__ import annotations

import contextlib
import re
import socket
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

from tests.web.shore import ShoreProcess, start_shore, wait_for


def _config(folder: Path, text: str) -> list[str]:
    path = folder / "shore.toml"
    path.write_text(text)
    return ["--config", str(path)]


@pytest.fixture(scope="module")
def shore(tmp_path_factory) -> Iterator[ShoreProcess]:
    folder = Path(tmp_path_factory.mktemp("server"))
    extra = _config(folder, "header_timeout_s = 1.0\nkeep_alive_s = 1\n")
    with start_shore(folder / "shore.sqlite3", [], extra=extra, fd_limit=(300, 300)) as app:
        yield app


def _address(url: str) -> tuple[str, int]:
    host, port = url.removeprefix("http://").split(":")
    return host, int(port)


def _closed_by_server(sock: socket.socket, timeout_s: float) -> bool:
    sock.settimeout(timeout_s)
    try:
        return sock.recv(1024) == b""
    except ConnectionResetError:
        return True
    except TimeoutError:
        return False


def test_an_idle_connection_is_closed(shore):
    with socket.create_connection(_address(shore.url), timeout=10) as sock:
        assert _closed_by_server(sock, 20.0)


def test_a_trickled_request_head_is_closed(shore):
    with socket.create_connection(_address(shore.url), timeout=10) as sock:
        deadline = time.monotonic() + 20.0
        closed = False
        for byte in b"GET /api/auth/status HTTP/1.1\r\nHost: x\r\nX-Slow: " + b"a" * 400:
            if time.monotonic() > deadline:
                break
            try:
                sock.send(bytes([byte]))
            except OSError:
                closed = True
                break
            if _closed_by_server(sock, 0.2):
                closed = True
                break
        assert closed, "a request head trickled byte by byte kept its connection"


def test_idle_sockets_beyond_the_descriptor_limit_leave_the_stop_reachable(shore):
    # the app's soft and hard limit are 300 descriptors; 400 idle sockets would take them all without a budget
    with contextlib.ExitStack() as stack:
        for _ in range(400):
            sock = stack.enter_context(socket.socket())
            sock.settimeout(10)
            with contextlib.suppress(OSError):
                sock.connect(_address(shore.url))
        r = httpx.post(f"{shore.stop_url}/api/estop", timeout=10)  # reachable: it answers (not logged in)
        assert r.status_code == 401, r.text
    wait_for(lambda: _status_ok(shore.url), 30.0, "the app to answer again")
    assert shore.output.count("Too many open files") <= 2, shore.output[-3000:]


def _status_ok(url: str) -> bool:
    try:
        return httpx.get(f"{url}/api/auth/status", timeout=5).status_code == 200
    except httpx.HTTPError:
        return False


def test_the_soft_descriptor_limit_is_raised_to_the_hard_one(tmp_path: Path):
    with start_shore(tmp_path / "shore.sqlite3", [], fd_limit=(256, 1024)) as app:
        (stop_pid,) = re.findall(r"usv-stop: ready pid=(\d+) ", app.output)  # the stop process, started by the app
        for pid in (app.pid, int(stop_pid)):
            limits = Path(f"/proc/{pid}/limits").read_text()
            (line,) = [x for x in limits.splitlines() if x.startswith("Max open files")]
            assert line.split()[3:5] == ["1024", "1024"], (pid, line)
