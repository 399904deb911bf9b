"""The shore app (FastAPI): plan, upload, watch and stop boats from a browser. ``python -m web`` / ``usv-shore``.

Modules: ``settings`` (one typed Settings: TOML + ``USV_SHORE_*`` + flags), ``app`` (``create_app``), ``deps``
(dependency aliases: Db, Viewer/Operator/Admin, StopAnyone), ``errors`` (gcs and other errors -> HTTP, once),
``api/`` (a router per resource: auth, missions, vehicles, commands, live), ``db`` + ``models`` + ``migrations/``
(SQLite in WAL mode through SQLAlchemy 2, Alembic at start), ``auth`` (argon2, sessions, CSRF, rate limit, API
tokens), ``missions`` (the editor's document <-> mission items and files, pure), ``fleet`` (links, boats, companion
state, uploads), ``stop`` (a stop thread per boat), ``stop_process`` (the stop's own process: it owns the vehicle
links, routes them to the app with ``mavlink_router``, and answers the stop with ``stop_server``, its HTTP
listener), ``stop_supervisor`` (the app starts, watches and restarts it), ``live``
(WebSocket fan-out), ``command_log``, ``static/`` (the page and the vendored Leaflet, Leaflet-Geoman, uPlot).
"""
