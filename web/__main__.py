"""``python -m web`` / ``usv-shore``: run the shore app.

    python -m web --vehicle udpout:127.0.0.1:14550 [--vehicle ...] [--host 127.0.0.1] [--port 8000]
                  [--db usv-shore.sqlite3] [--config shore.toml]

Exit status 2 for bad flags or settings (the message names them), 1 when the database or a link cannot be opened.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="usv-shore", description="The shore app: plan, upload, watch and stop "
                                     "boats from a browser.")  # fmt: skip
    parser.add_argument("--vehicle", action="append", metavar="CONNECTION",
                        help="MAVLink link to one or more boats, e.g. udpout:127.0.0.1:14550 or /dev/ttyUSB0,57600 "
                             "(repeatable; boats are told apart by system id)")  # fmt: skip
    parser.add_argument("--host", help="address to listen on (default 127.0.0.1; any other needs a password set)")
    parser.add_argument("--port", type=int, help="TCP port (default 8000)")
    parser.add_argument("--stop-port", type=int, help="the emergency stop's own TCP port (default: --port + 1)")
    parser.add_argument("--db", type=Path, help="SQLite database file (default usv-shore.sqlite3)")
    parser.add_argument("--config", type=Path, help="TOML settings file (keys as in web/settings.py)")
    parser.add_argument("--signing-key", type=Path, metavar="FILE",
                        help="MAVLink 2 signing key file: sign every link, drop unsigned and replayed frames")
    return parser


def _check_free(host: str, port: int, name: str) -> None:
    """OSError naming the setting when ``port`` cannot be listened on."""
    import socket

    if port == 0:
        return
    with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET) as probe:
        try:
            probe.bind((host, port))
        except OSError as exc:
            raise OSError(f"{name} {port}: cannot listen on {host}:{port}: {exc.strerror or exc}") from None


def _end_previous_stop_process(db: Path) -> None:
    """The stop process a previous app on this database left running (it outlives the app on purpose) holds the stop
    port and the vehicle links: end it before starting ours (``web.stop_pidfile``)."""
    from web.stop_pidfile import end_previous, pid_file

    ended = end_previous(pid_file(db))
    if ended is not None:
        print(f"usv-shore: ended the stop process a previous app left running (pid {ended}): it held the stop port "
              "and the vehicle links", file=sys.stderr, flush=True)  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    # pydantic is imported once the flags parse: --help and a bad flag answer without it (bench_cli_startup)
    from web.settings import SettingsError, load_settings

    try:
        settings = load_settings(args.config, vehicles=args.vehicle, host=args.host, port=args.port,
                                 stop_port=args.stop_port, db=args.db, signing_key=args.signing_key)
    except SettingsError as exc:
        parser.error(str(exc))
    if settings.signing_key is None:
        print("usv-shore: warning: MAVLink links UNSIGNED: anyone on the radio can command the boat "
              "(give --signing-key)", file=sys.stderr, flush=True)  # fmt: skip
    from web.tiles import TilesError, open_tiles

    if settings.tiles is not None:
        try:  # a missing or unreadable base map is reported at once (web.tiles imports nothing heavy)
            open_tiles(settings.tiles).close()
        except TilesError as exc:
            print(f"usv-shore: {exc}", file=sys.stderr)
            return 1
    from web.db import DatabaseError, open_database

    if not settings.loopback:
        try:
            factory = open_database(settings.db)
        except DatabaseError as exc:
            print(f"usv-shore: {exc}", file=sys.stderr)
            return 1
        from web.auth import user_count

        with factory() as db:
            has_users = user_count(db) > 0
        factory.kw["bind"].dispose()
        if settings.admin_password is None and not has_users:
            parser.error(f"--host {settings.host}: refusing to listen beyond loopback without a password: set "
                         "admin_password in the config (or USV_SHORE_ADMIN_PASSWORD), or create the admin on "
                         "127.0.0.1 first")  # fmt: skip
    from gcs.errors import LinkError, SigningKeyError
    from web.app import create_app, open_fleet
    from web.stop_supervisor import StopProcessError

    try:
        open_database(settings.db).kw["bind"].dispose()  # a bad file is reported here, not as a start-up traceback
        if settings.stop_process:
            _end_previous_stop_process(settings.db)
            _check_free(settings.host, settings.stop_listen_port, "stop_port")
        fleet = open_fleet(settings)
    except SigningKeyError as exc:
        parser.error(f"signing_key: {exc}")
    except (DatabaseError, LinkError, OSError, StopProcessError) as exc:
        print(f"usv-shore: {exc}", file=sys.stderr)
        return 1
    from web.server import serve

    serve(create_app(settings, fleet), settings)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
