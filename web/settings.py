"""The shore app's settings: one typed object, from defaults, a TOML file, environment variables and the command line.

Precedence (highest first): command-line flags (``python -m web --port ...``), environment variables
``USV_SHORE_<NAME>`` (e.g. ``USV_SHORE_ADMIN_PASSWORD``; lists as JSON, ``USV_SHORE_VEHICLES='["udpout:..."]'``),
the TOML file (``--config FILE``, keys as the field names below, top level), then the defaults. Every value is
checked where it enters: a bad key or value is a ``SettingsError`` naming it.
"""

from __future__ import annotations

import ipaddress
import tomllib
from pathlib import Path
from typing import Any

from pydantic import Field, ValidationError, field_validator, model_validator
from pydantic_settings import BaseSettings, PydanticBaseSettingsSource, SettingsConfigDict

from web import passwords

ENV_PREFIX = "USV_SHORE_"


class SettingsError(ValueError):
    """A setting that cannot be used; the message names the key (and the file) and why."""


class Settings(BaseSettings):
    """Everything the shore app can be told. Times in seconds, rates in Hz."""

    model_config = SettingsConfigDict(env_prefix=ENV_PREFIX, extra="forbid", frozen=True)

    vehicles: list[str] = Field(default_factory=list, description="MAVLink connection strings, one per link")
    signing_key: Path | None = Field(None, description="MAVLink 2 signing key file (64 hex digits or a passphrase): "
                                     "every link signs and drops unsigned or replayed frames; none: unsigned")
    host: str = Field("127.0.0.1", description="address to listen on")
    port: int = Field(8000, ge=0, le=65535)
    stop_port: int | None = Field(None, ge=0, le=65535,
                                  description="the emergency stop's own listener (default port + 1; 0: any free)")
    stop_process: bool = Field(True, description="route the vehicle links through the stop process "
                               "(web.stop_process), which answers stop_port; false: the app opens the links itself "
                               "and no stop listener runs")
    db: Path = Field(Path("usv-shore.sqlite3"), description="SQLite database file")
    admin_user: str = Field("admin", min_length=1, max_length=64)
    admin_password: str | None = Field(None, max_length=256,
                                       description="first admin's password (the rule of web.passwords applies)")
    first_run_token_ttl_s: float = Field(24 * 3600.0, gt=0, le=30 * 24 * 3600,
                                         description="the first-run token (no user yet) is refused after this; "
                                         "restart the app for a new one")
    session_ttl_s: float = Field(12 * 3600.0, gt=0, le=30 * 24 * 3600)
    login_attempts_per_minute: int = Field(5, ge=1, le=1000)
    stream_hz: float = Field(10.0, ge=5.0, le=50.0, description="WebSocket push rate")
    history_s: float = Field(300.0, gt=0, le=3600.0, description="plot and track history kept for catch-up")
    stale_after_s: float = Field(3.0, gt=0, le=60.0, description="telemetry older than this raises the alarm")
    telemetry_hz: int = Field(5, ge=1, le=50, description="stream rate asked of each flight controller")
    companion_lost_after_s: float = Field(3.0, gt=0, le=60.0)
    tile_url: str | None = Field(None, description="map tiles, e.g. /tiles/{z}/{x}/{y}.png or an http URL")
    tiles: Path | None = Field(None, description="offline base map served at /tiles: an XYZ tile directory, an "
                               ".mbtiles or a .pmtiles file (web.tiles)")
    tiles_dir: Path | None = Field(None, description="the old name of tiles (kept working; read as tiles)")
    max_mission_waypoints: int = Field(2000, ge=1, le=32000, description="waypoints a saved mission may hold (the "
                                       "vehicle gets up to 2n + 1 items: home and a speed change per leg)")
    # the sanity checks before an upload (web.mission_checks): over a limit the upload is refused, nothing is sent
    max_distance_from_vehicle_m: float = Field(5000.0, gt=0, le=2.1e7,
                                               description="the boat to the mission's first waypoint, at most")
    max_leg_m: float = Field(10_000.0, gt=0, le=2.1e7, description="the longest leg between two waypoints")
    max_total_length_m: float = Field(100_000.0, gt=0, le=1e9, description="the mission's length, waypoint 1 on")
    min_speed_m_s: float = Field(0.2, gt=0, le=50.0, description="the slowest leg speed a mission may set")
    max_speed_m_s: float = Field(10.0, gt=0, le=50.0, description="the fastest leg speed a mission may set")
    fence_margin_m: float = Field(2.0, ge=0, le=100.0, description="how close to its own fence a mission may come "
                                  "(set it to the boats' FENCE_MARGIN): a leg nearer the line is refused")
    secure_cookies: bool = Field(False, description="mark cookies Secure (behind HTTPS)")
    trusted_proxies: list[str] = Field(default_factory=list, description="reverse proxies (addresses or networks, "
                                       "e.g. 127.0.0.1 or 10.0.0.0/8) whose X-Forwarded-Proto and X-Forwarded-For "
                                       "are believed: https from one marks the cookie Secure; default none")
    # request and connection limits (web.limits, web.__main__): nothing a client sends may hold up the app or the stop
    max_body_bytes: int = Field(64 * 1024, ge=1024, le=10_000_000,
                                description="request body limit of every route not named below (logins, commands)")
    max_mission_body_bytes: int = Field(2_000_000, ge=1024, le=100_000_000,
                                        description="body limit of a mission saved as JSON (POST/PUT /api/missions)")
    max_import_bytes: int = Field(10_500_000, ge=1024, le=100_000_000,
                                  description="body limit of a mission file import (multipart: the file, framing)")
    max_connections: int = Field(512, ge=16, le=100_000, description="HTTP and WebSocket connections open at once")
    header_timeout_s: float = Field(10.0, gt=0, le=300.0,
                                    description="a connection must send a whole request head this soon, else closed")
    keep_alive_s: int = Field(5, ge=1, le=300, description="an idle connection between requests is closed after")
    max_header_bytes: int = Field(16 * 1024, ge=4096, le=1_000_000, description="the longest request head")

    # telemetry logs (web.tlog_recorder): every boat's link recorded as a .tlog, one file per boat and session
    tlog_dir: Path | None = Field(None, description="where the .tlog files go (default: tlogs/ beside the database)")
    tlog_rotate_bytes: int = Field(64 * 1024 * 1024, ge=16 * 1024, le=1 << 40,
                                   description="a boat's log goes on in a new file past this size")
    tlog_keep_bytes: int = Field(2 * 1024**3, ge=16 * 1024, le=1 << 50,
                                 description="all logs together, at most: past it the oldest files are removed")
    # the companion's engagement logs uploaded by `stack boat logs push` (web.companion_logs)
    companion_log_dir: Path | None = Field(None, description="where uploaded companion engagement logs go (default: "
                                           "companion-logs/ beside the database)")
    max_companion_log_bytes: int = Field(32_000_000, ge=16 * 1024, le=1_000_000_000,
                                         description="body limit of a companion log upload (CSV, sidecar, multipart)")

    @field_validator("vehicles")
    @classmethod
    def _vehicles_not_blank(cls, value: list[str]) -> list[str]:
        for index, url in enumerate(value):
            if not url.strip():
                raise ValueError(f"vehicles[{index}] is empty: give a connection such as udpout:127.0.0.1:14550")
        return value

    @field_validator("trusted_proxies")
    @classmethod
    def _proxies_are_addresses(cls, value: list[str]) -> list[str]:
        for index, entry in enumerate(value):
            try:
                ipaddress.ip_network(entry.strip(), strict=False)
            except ValueError:
                raise ValueError(f"trusted_proxies[{index}] {entry!r} is not an IP address or network "
                                 "(e.g. 127.0.0.1, ::1 or 10.0.0.0/8)") from None  # fmt: skip
        return [entry.strip() for entry in value]

    @model_validator(mode="before")
    @classmethod
    def _tiles_dir_is_tiles(cls, values: Any) -> Any:
        """``tiles_dir`` (the old name) is read as ``tiles``; the app uses ``tiles`` only."""
        if not isinstance(values, dict) or values.get("tiles_dir") is None:
            return values
        old, new = values["tiles_dir"], values.get("tiles")
        if new is not None and Path(str(new)) != Path(str(old)):
            raise ValueError(f"tiles {new} and tiles_dir {old} differ: set tiles only (tiles_dir is its old name)")
        return {**values, "tiles": old, "tiles_dir": None}

    @model_validator(mode="after")
    def _admin_password_rule(self) -> Settings:
        if self.admin_password is not None and (broken := passwords.problem(self.admin_user, self.admin_password)):
            raise ValueError(f"admin_{broken}")
        return self

    @model_validator(mode="after")
    def _speed_range(self) -> Settings:
        if self.min_speed_m_s > self.max_speed_m_s:
            raise ValueError(f"min_speed_m_s {self.min_speed_m_s:g} is above max_speed_m_s {self.max_speed_m_s:g}")
        return self

    @model_validator(mode="after")
    def _tlog_limits(self) -> Settings:
        if self.tlog_keep_bytes < self.tlog_rotate_bytes:
            raise ValueError(f"tlog_keep_bytes {self.tlog_keep_bytes} is below tlog_rotate_bytes "
                             f"{self.tlog_rotate_bytes}: the log being written could not be kept")  # fmt: skip
        return self

    @property
    def tlog_directory(self) -> Path:
        return self.tlog_dir if self.tlog_dir is not None else Path(self.db).parent / "tlogs"

    @property
    def companion_log_directory(self) -> Path:
        return self.companion_log_dir if self.companion_log_dir is not None else Path(self.db).parent / "companion-logs"

    @property
    def stop_listen_port(self) -> int:
        if self.stop_port is not None:
            return self.stop_port
        return 0 if self.port in (0, 65535) else self.port + 1

    @property
    def loopback(self) -> bool:
        """The listening address is reachable from this machine only."""
        if self.host == "localhost":
            return True
        try:
            return ipaddress.ip_address(self.host).is_loopback
        except ValueError:
            return False

    @classmethod
    def settings_customise_sources(
        cls,
        settings_cls: type[BaseSettings],
        init_settings: PydanticBaseSettingsSource,
        env_settings: PydanticBaseSettingsSource,
        dotenv_settings: PydanticBaseSettingsSource,
        file_secret_settings: PydanticBaseSettingsSource,
    ) -> tuple[PydanticBaseSettingsSource, ...]:
        return init_settings, env_settings  # the TOML file comes in as init values below; no .env, no secrets dir


def load_settings(config: Path | None = None, **overrides: Any) -> Settings:
    """Settings from ``config`` (TOML), the environment and ``overrides`` (None values ignored), checked.

    Environment variables override the file; ``overrides`` (the command line) override both.
    """
    values: dict[str, Any] = {}
    source = "settings"
    if config is not None:
        source = str(config)
        try:
            values = tomllib.loads(Path(config).read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise SettingsError(f"{config}: config file not found") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise SettingsError(f"{config}: cannot read: {exc}") from None
        except tomllib.TOMLDecodeError as exc:
            raise SettingsError(f"{config}: not valid TOML: {exc}") from None
    env_keys = {name for name in Settings.model_fields if _env_name(name) in _environ()}
    values = {k: v for k, v in values.items() if k not in env_keys}  # the environment wins over the file
    values.update({k: v for k, v in overrides.items() if v is not None})
    try:
        return Settings(**values)
    except ValidationError as exc:
        problems = "; ".join(
            f"{'.'.join(str(p) for p in err['loc']) or 'settings'}: {err['msg']}" for err in exc.errors()
        )
        raise SettingsError(f"{source}: {problems}") from None


def _env_name(field: str) -> str:
    return f"{ENV_PREFIX}{field}".upper()


def _environ() -> dict[str, str]:
    import os

    return {k.upper(): v for k, v in os.environ.items()}


__all__ = ["ENV_PREFIX", "Settings", "SettingsError", "load_settings"]
