"""Limits before work, against a real ``python -m web``: bodies over a route's limit are refused before they are read
(declared or streamed), error answers never echo the input, missions hold at most ``max_mission_waypoints``, and the
stop listener never reads a long body's tail as a new request."""

from __future__ import annotations

import contextlib
import select
import socket
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

from tests.web.shore import ShoreProcess, login, start_shore

MAX_WAYPOINTS = 5
MAX_COMPANION_LOG = 100_000  # over the 64 KiB of the other routes


@pytest.fixture(scope="module")
def shore(tmp_path_factory) -> Iterator[ShoreProcess]:
    folder = Path(tmp_path_factory.mktemp("limits"))
    config = folder / "shore.toml"
    config.write_text(f"max_mission_waypoints = {MAX_WAYPOINTS}\nmax_companion_log_bytes = {MAX_COMPANION_LOG}\n")
    with start_shore(folder / "shore.sqlite3", [], extra=["--config", str(config)]) as app:
        yield app


def _address(url: str) -> tuple[str, int]:
    host, port = url.removeprefix("http://").split(":")
    return host, int(port)


def _rss_kib(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    raise AssertionError("no VmRSS")


def _read_answer(sock: socket.socket, timeout_s: float = 20.0) -> bytes:
    """What the server sent until it closed the connection (or ``timeout_s``)."""
    sock.settimeout(timeout_s)
    data = b""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            chunk = sock.recv(65536)
        except (ConnectionResetError, TimeoutError):
            break
        if not chunk:
            break
        data += chunk
    return data


def _status(answer: bytes) -> int:
    return int(answer.split(b" ", 2)[1])


def test_a_declared_50_mb_body_is_refused_before_it_is_read(shore):
    before = _rss_kib(shore.pid)
    with socket.create_connection(_address(shore.url), timeout=20) as sock:
        sock.sendall(b"POST /api/missions HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
                     b"Content-Length: 50000000\r\n\r\n")  # fmt: skip
        answer = _read_answer(sock)  # the answer comes with no byte of the body sent: it was never waited for
    assert _status(answer) == 413, answer
    assert b"connection: close" in answer.lower()
    assert b"limit of 2000000 bytes" in answer
    assert b"frame-ancestors 'none'" in answer and b"x-frame-options: DENY" in answer  # on the 413 too
    with socket.create_connection(_address(shore.url), timeout=20) as sock:
        sock.sendall(b"POST /api/missions HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
                     b"Content-Length: 50000000\r\n\r\n")  # fmt: skip
        sent = 0
        with pytest.raises(OSError):  # the server closes: the 50 MB cannot all be pushed
            for _ in range(50):
                sock.sendall(b"[" * 1_000_000)
                sent += 1_000_000
    assert sent < 50_000_000
    assert _rss_kib(shore.pid) - before < 20_000  # the app did not take the body in (it grew 190 MB before)
    assert httpx.get(f"{shore.url}/api/auth/status", timeout=10).status_code == 200


def _stream_chunked(shore: ShoreProcess, request_head: bytes, cap: int) -> tuple[int, bytes]:
    """Send a chunked body until the server answers: (bytes of body sent, the answer)."""
    chunk = b"x" * 16384
    sent = 0
    with socket.create_connection(_address(shore.url), timeout=20) as sock:
        sock.sendall(request_head + b"Transfer-Encoding: chunked\r\n\r\n")
        for _ in range(2000):  # at most 32 MB
            readable, _, _ = select.select([sock], [], [], 0.02)
            if readable:
                break
            try:
                sock.sendall(b"%x\r\n%s\r\n" % (len(chunk), chunk))
            except OSError:
                break
            sent += len(chunk)
        answer = _read_answer(sock)
    assert sent < cap + 8_000_000, f"{sent} bytes went in before the cut-off at {cap}"
    return sent, answer


def test_a_chunked_body_over_the_limit_is_cut_off_while_it_streams(shore):
    sent, answer = _stream_chunked(shore, b"POST /api/auth/login HTTP/1.1\r\nHost: x\r\n"
                                          b"Content-Type: application/json\r\n", 64 * 1024)  # fmt: skip
    assert _status(answer) == 413, answer
    assert b"limit of 65536 bytes" in answer


def test_a_multipart_import_is_capped_while_it_streams(shore):
    head = (b"POST /api/missions/import HTTP/1.1\r\nHost: x\r\n"
            b"Content-Type: multipart/form-data; boundary=BOUNDARY\r\n")  # fmt: skip
    sent, answer = _stream_chunked(shore, head, 10_500_000)
    assert _status(answer) == 413, answer  # cut off at the cap, before the (unauthenticated) request is refused


def test_a_companion_log_upload_has_its_own_limit(shore):
    def declared(length: int) -> bytes:
        with socket.create_connection(_address(shore.url), timeout=20) as sock:
            sock.sendall(b"POST /api/companion-logs?system_id=1 HTTP/1.1\r\nHost: x\r\nConnection: close\r\n"
                         b"Content-Type: multipart/form-data; boundary=B\r\nContent-Length: %d\r\n\r\n" % length)
            if length <= MAX_COMPANION_LOG:
                sock.sendall(b"x" * length)
            return _read_answer(sock)

    over = declared(MAX_COMPANION_LOG + 1)
    assert _status(over) == 413 and f"limit of {MAX_COMPANION_LOG} bytes".encode() in over, over
    under = declared(MAX_COMPANION_LOG)  # over every other route's 64 KiB: through the limit, read (not multipart)
    assert _status(under) == 400 and b"multipart" in under, under


def test_validation_errors_name_the_field_but_never_echo_the_input(shore):
    with contextlib.closing(login(shore.url)) as client:
        marker = "ECHO-" + "z" * 5000
        r = client.post("/api/missions", json={"name": "m", "document": {"waypoints": [{"lat": marker, "lon": 1}]}})
        assert r.status_code == 422
        assert "ECHO-" not in r.text and len(r.text) < 2000
        (error,) = r.json()["detail"]
        assert error["loc"] == ["body", "document", "waypoints", 0, "lat"] and error["type"] and error["msg"]
        assert set(error) == {"loc", "msg", "type"}
        r = client.post("/api/missions", json={"name": "m", "document": {"waypoints": [{"lat": 1, "lon": 1}]},
                                               "x" * 3000: 1})  # fmt: skip
        assert r.status_code == 422 and "x" * 100 not in r.text  # an unknown key is named, cut short


@pytest.mark.parametrize("lat", ["45.5", True])
def test_coordinates_must_be_json_numbers(shore, lat):
    with contextlib.closing(login(shore.url)) as client:
        r = client.post("/api/missions", json={"name": "m", "document": {"waypoints": [{"lat": lat, "lon": 1.0}]}})
        assert r.status_code == 422, r.text
        assert r.json()["detail"][0]["loc"][-1] == "lat"


def test_max_mission_waypoints_is_enforced_on_save_and_import(shore):
    with contextlib.closing(login(shore.url)) as client:
        waypoints = [{"lat": 45.0 + i * 1e-4, "lon": 126.0} for i in range(MAX_WAYPOINTS + 1)]
        r = client.post("/api/missions", json={"name": "m", "document": {"waypoints": waypoints}})
        assert r.status_code == 422 and "max_mission_waypoints" in r.text, r.text
        r = client.post("/api/missions", json={"name": "m", "document": {"waypoints": waypoints[:MAX_WAYPOINTS]}})
        assert r.status_code == 201, r.text
        mission_id = r.json()["id"]
        r = client.put(f"/api/missions/{mission_id}", json={"name": "m", "document": {"waypoints": waypoints}})
        assert r.status_code == 422 and "max_mission_waypoints" in r.text
        lines = ["QGC WPL 110", "0\t1\t0\t16\t0\t0\t0\t0\t45.0\t126.0\t0\t1"]
        lines += [f"{i}\t0\t3\t16\t0\t0\t0\t0\t{45.0 + i * 1e-4}\t126.0\t0\t1" for i in range(1, MAX_WAYPOINTS + 2)]
        r = client.post("/api/missions/import", files={"file": ("big.waypoints", "\n".join(lines) + "\n")})
        assert r.status_code == 422 and "max_mission_waypoints" in r.text, r.text


def test_deeply_nested_json_is_a_clear_4xx(shore):
    with contextlib.closing(login(shore.url)) as client:
        r = client.post("/api/missions", content=b"[" * 200_000, headers={"Content-Type": "application/json"})
        assert 400 <= r.status_code < 500, r.text
        assert client.get("/api/auth/me").status_code == 200


def test_stop_listener_refuses_a_long_body_and_never_reads_its_tail_as_a_request(shore):
    smuggled = b"POST /api/estop HTTP/1.1\r\nHost: x\r\nContent-Length: 0\r\n\r\n"
    body = b"a" * 65536 + smuggled
    with socket.create_connection(_address(shore.stop_url), timeout=20) as sock:
        sock.sendall(b"POST /api/estop HTTP/1.1\r\nHost: x\r\nContent-Length: %d\r\n\r\n" % len(body))
        answer = _read_answer(sock)
    assert _status(answer) == 413, answer
    assert answer.count(b"HTTP/1.1 ") == 1  # one answer, then the connection closed: the tail was not a request
    with socket.create_connection(_address(shore.stop_url), timeout=20) as sock:
        sock.sendall(b"POST /api/estop HTTP/1.1\r\nHost: x\r\nTransfer-Encoding: chunked\r\n\r\n"
                     b"%x\r\n%s\r\n0\r\n\r\n" % (len(smuggled), smuggled))  # fmt: skip
        answer = _read_answer(sock)
    assert _status(answer) == 400 and answer.count(b"HTTP/1.1 ") == 1, answer


def test_every_answer_carries_the_security_headers(shore):
    answers = [httpx.get(f"{shore.url}{path}", timeout=10) for path in ("/", "/static/app.js", "/api/auth/status",
                                                                          "/api/nowhere", "/api/auth/me")]
    assert [r.status_code for r in answers] == [200, 200, 200, 404, 401]
    for r in answers:
        csp = r.headers["content-security-policy"]
        assert "frame-ancestors 'none'" in csp and "script-src 'self';" in csp
        assert "unsafe-inline" not in csp.split("script-src", 1)[1].split(";", 1)[0]
        assert f"http://127.0.0.1:{shore.stop_url.rsplit(':', 1)[1]}" in csp  # the page may call its stop listener
        assert r.headers["x-frame-options"] == "DENY"
        assert r.headers["x-content-type-options"] == "nosniff"
        assert r.headers["referrer-policy"] == "no-referrer"
