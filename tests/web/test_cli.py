"""``python -m web`` as a process: flags, settings from TOML and the environment, the loopback rule, bad input."""

from __future__ import annotations

import os
import subprocess
import sys
from contextlib import closing
from pathlib import Path

import httpx
import pytest

from tests.web.shore import ADMIN_PASSWORD, free_tcp_port, login, start_shore
from web.settings import SettingsError, load_settings


def run(*args: str, env: dict[str, str] | None = None, timeout: float = 60.0) -> subprocess.CompletedProcess:
    clean = {k: v for k, v in os.environ.items() if not k.startswith("USV_SHORE_")}
    return subprocess.run([sys.executable, "-m", "web", *args], capture_output=True, text=True, timeout=timeout,
                          env={**clean, **(env or {})}, stdin=subprocess.DEVNULL)  # fmt: skip


def test_refuses_beyond_loopback_without_a_password(tmp_path: Path):
    r = run("--host", "0.0.0.0", "--db", str(tmp_path / "a.sqlite3"), "--port", str(free_tcp_port()))
    assert r.returncode == 2
    assert "--host 0.0.0.0: refusing to listen beyond loopback without a password" in r.stderr


def test_listens_beyond_loopback_with_a_password(tmp_path: Path):
    port = free_tcp_port()
    with start_shore(tmp_path / "a.sqlite3", [], port=port, extra=["--host", "0.0.0.0"]) as shore, \
            closing(login(shore.url)) as api:
        assert api.get("/api/auth/me").json()["username"] == "admin"


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--port", "70000"], "port"),
        (["--port", "eighty"], "--port: invalid int value"),
        (["--vehicle", ""], "vehicles[0] is empty"),
        (["--frobnicate"], "unrecognized arguments"),
        (["--config", "/nonexistent/shore.toml"], "config file not found"),
    ],
)
def test_bad_flags_exit_2_naming_them(tmp_path: Path, args: list[str], message: str):
    r = run(*args, "--db", str(tmp_path / "a.sqlite3"))
    assert r.returncode == 2, r.stderr
    assert message in r.stderr


def test_bad_config_keys_and_values_are_named(tmp_path: Path):
    config = tmp_path / "shore.toml"
    config.write_text('stream_hz = 2\nmystery = "x"\n')
    r = run("--config", str(config), "--db", str(tmp_path / "a.sqlite3"))
    assert r.returncode == 2
    assert "stream_hz" in r.stderr and "mystery" in r.stderr and str(config) in r.stderr
    config.write_text("port = [1, 2\n")
    r = run("--config", str(config))
    assert r.returncode == 2 and "not valid TOML" in r.stderr


def test_a_link_that_cannot_open_exits_1_naming_it(tmp_path: Path):
    r = run("--vehicle", "/not/a/device", "--db", str(tmp_path / "a.sqlite3"), "--port", str(free_tcp_port()))
    assert r.returncode == 1, r.stderr
    assert "usv-shore: connection '/not/a/device' is not a link" in r.stderr and "Traceback" not in r.stderr
    (tmp_path / "bad.sqlite3").write_bytes(b"not sqlite" * 500)
    r = run("--db", str(tmp_path / "bad.sqlite3"), "--port", str(free_tcp_port()))
    assert r.returncode == 1 and "bad.sqlite3" in r.stderr and "Traceback" not in r.stderr


def test_settings_precedence_file_then_environment_then_flags(tmp_path: Path, monkeypatch):
    config = tmp_path / "shore.toml"
    config.write_text('port = 9001\nstream_hz = 12\ntile_url = "/tiles/{z}/{x}/{y}.png"\n')
    monkeypatch.setenv("USV_SHORE_STREAM_HZ", "20")
    monkeypatch.setenv("USV_SHORE_VEHICLES", '["udpout:127.0.0.1:14550"]')
    s = load_settings(config, port=None)
    assert (s.port, s.stream_hz, s.tile_url, s.vehicles) == (9001, 20.0, "/tiles/{z}/{x}/{y}.png",
                                                             ["udpout:127.0.0.1:14550"])  # fmt: skip
    assert load_settings(config, port=9100).port == 9100
    monkeypatch.setenv("USV_SHORE_STREAM_HZ", "fast")
    with pytest.raises(SettingsError, match="stream_hz"):
        load_settings(config)


def test_first_run_token_is_printed_when_no_password(tmp_path: Path):
    with start_shore(tmp_path / "a.sqlite3", [], password=None) as shore:
        assert httpx.get(f"{shore.url}/api/auth/status").json() == {"needs_setup": True}
        assert "First-run token (shown once):" in shore.output
        assert "it expires in 24 h" in shore.output  # first_run_token_ttl_s, said where the token is printed
    assert ADMIN_PASSWORD not in shore.output
