"""``X-Forwarded-Proto`` and ``X-Forwarded-For`` are believed from ``trusted_proxies`` only (a real ``python -m web``
behind no proxy, and behind one on 127.0.0.1): https from a trusted proxy marks the session cookie Secure; from
anyone else the headers change nothing, not the cookie and not the address the login limit counts."""

from __future__ import annotations

from pathlib import Path

import httpx
import pytest

from tests.web.shore import ADMIN_PASSWORD, start_shore
from web.settings import SettingsError, load_settings


def _login(url: str, headers: dict[str, str], password: str = ADMIN_PASSWORD) -> httpx.Response:
    return httpx.post(f"{url}/api/auth/login", json={"username": "admin", "password": password}, headers=headers,
                      timeout=30)  # fmt: skip


def _secure(r: httpx.Response) -> bool:
    (cookie,) = [v for k, v in r.headers.multi_items() if k.lower() == "set-cookie"]
    return "secure" in [part.strip().lower() for part in cookie.split(";")]


def test_forwarded_headers_from_anyone_are_ignored(tmp_path: Path):
    with start_shore(tmp_path / "a.sqlite3", []) as shore:
        r = _login(shore.url, {"X-Forwarded-Proto": "https"})
        assert r.status_code == 200 and not _secure(r)
        # a client cannot pose as many addresses to get past the login limit (5 a minute per user and address)
        codes = [_login(shore.url, {"X-Forwarded-For": f"10.0.0.{n}"}, "wrong-password").status_code
                 for n in range(6)]  # fmt: skip
        assert codes == [401] * 5 + [429], codes


def test_https_from_a_trusted_proxy_makes_the_cookie_secure(tmp_path: Path):
    config = tmp_path / "shore.toml"
    config.write_text('trusted_proxies = ["127.0.0.1", "::1"]\n')
    with start_shore(tmp_path / "b.sqlite3", [], extra=["--config", str(config)]) as shore:
        r = _login(shore.url, {"X-Forwarded-Proto": "https"})
        assert r.status_code == 200 and _secure(r)
        r = _login(shore.url, {})
        assert r.status_code == 200 and not _secure(r)
        port = shore.url.rsplit(":", 1)[1]
        ask = {"Access-Control-Request-Method": "POST", "Origin": f"https://127.0.0.1:{port}"}
        assert httpx.options(f"{shore.stop_url}/api/estop", headers=ask, timeout=10).status_code == 204


def test_untrusted_proxy_address_and_bad_entries(tmp_path: Path):
    config = tmp_path / "shore.toml"
    config.write_text('trusted_proxies = ["10.9.9.9"]\n')
    with start_shore(tmp_path / "c.sqlite3", [], extra=["--config", str(config)]) as shore:
        r = _login(shore.url, {"X-Forwarded-Proto": "https"})
        assert r.status_code == 200 and not _secure(r)
    with pytest.raises(SettingsError, match=r"trusted_proxies\[1\] 'proxy.example' is not an IP address"):
        load_settings(trusted_proxies=["10.0.0.0/8", "proxy.example"])
