"""Login limits against a real ``python -m web``: per (user, address), recorded before the password is checked (so
concurrent attempts cannot slip through), and wrong passwords from one address never lock the user out elsewhere.
Two loopback addresses stand for two machines: the client socket is bound to 127.0.0.2 or 127.0.0.1."""

from __future__ import annotations

import contextlib
from collections import Counter
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import httpx
import pytest

from tests.web.shore import ADMIN_PASSWORD, ShoreProcess, start_shore


@pytest.fixture
def shore(tmp_path: Path) -> Iterator[ShoreProcess]:
    with start_shore(tmp_path / "shore.sqlite3", []) as app:
        yield app


def _from(address: str, shore: ShoreProcess) -> httpx.Client:
    return httpx.Client(base_url=shore.url, timeout=60.0, transport=httpx.HTTPTransport(local_address=address))


def _login(client: httpx.Client, password: str) -> int:
    return client.post("/api/auth/login", json={"username": "admin", "password": password}).status_code


def _rss_kib(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    raise AssertionError("no VmRSS")


def test_wrong_passwords_from_one_address_do_not_lock_the_user_out_elsewhere(shore):
    with _from("127.0.0.2", shore) as attacker, _from("127.0.0.1", shore) as operator:
        assert [_login(attacker, "wrong-password") for _ in range(5)] == [401] * 5
        r = attacker.post("/api/auth/login", json={"username": "admin", "password": ADMIN_PASSWORD})
        assert r.status_code == 429 and "127.0.0.2" in r.json()["detail"]
        assert int(r.headers["Retry-After"]) >= 60
        assert _login(operator, ADMIN_PASSWORD) == 200  # the real admin, from another machine


def test_concurrent_attempts_are_counted_before_the_password_is_checked(shore):
    before = _rss_kib(shore.pid)
    with contextlib.ExitStack() as stack:
        clients = [stack.enter_context(_from("127.0.0.2", shore)) for _ in range(100)]
        with ThreadPoolExecutor(100) as pool:
            answers = Counter(pool.map(lambda c: _login(c, "wrong-password"), clients))
    assert answers[401] == 5 and answers[429] == 95, answers  # 44 of 100 were checked before
    assert _rss_kib(shore.pid) - before < 300_000  # 2 argon2 checks at once at most (it grew 850 MiB before)
    with _from("127.0.0.1", shore) as operator:
        assert _login(operator, ADMIN_PASSWORD) == 200


def test_lockouts_in_a_row_back_off_and_a_success_clears_them():
    from web.auth import LoginLimiter

    now = [0.0]
    limiter = LoginLimiter(3, clock=lambda: now[0])
    waits = []
    for _ in range(3):
        assert [limiter.attempt("admin", "10.0.0.9") for _ in range(3)] == [0.0] * 3
        waits.append(limiter.attempt("admin", "10.0.0.9"))
        now[0] += waits[-1] + 0.1
    assert waits == [60.0, 120.0, 240.0]
    assert limiter.attempt("admin", "10.0.0.8") == 0.0  # another address is not locked out
    limiter.succeeded("admin", "10.0.0.9")
    assert limiter.attempt("admin", "10.0.0.9") == 0.0
