"""The SQLite store: one file in WAL mode (readers never block the writer; a crash loses no committed row), schema
brought to the newest version by Alembic at start, so a database made by an older version opens in this one."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from sqlalchemy import Engine, create_engine, event
from sqlalchemy.orm import Session, sessionmaker

MIGRATIONS = Path(__file__).resolve().parent / "migrations"


class DatabaseError(RuntimeError):
    """The database file cannot be opened or migrated (message names the file)."""


def make_engine(path: Path) -> Engine:
    """An engine on the SQLite file ``path``: WAL, synchronous FULL, foreign keys on, 10 s busy timeout."""
    engine = create_engine(f"sqlite:///{path}", connect_args={"timeout": 10.0, "check_same_thread": False})

    @event.listens_for(engine, "connect")
    def _pragmas(dbapi_conn, _record) -> None:
        cur = dbapi_conn.cursor()
        cur.execute("PRAGMA journal_mode=WAL")
        cur.execute("PRAGMA synchronous=FULL")
        cur.execute("PRAGMA foreign_keys=ON")
        cur.close()

    return engine


def migrate(engine: Engine) -> None:
    """Upgrade the schema to Alembic's head (creates it in an empty file)."""
    from alembic import command
    from alembic.config import Config

    cfg = Config()
    cfg.set_main_option("script_location", str(MIGRATIONS))
    with engine.begin() as conn:
        cfg.attributes["connection"] = conn
        command.upgrade(cfg, "head")


def open_database(path: Path) -> sessionmaker[Session]:
    """Open (create) and migrate the database at ``path``; a session factory for it. DatabaseError if it cannot."""
    path = Path(path)
    if path.exists() and path.is_dir():
        raise DatabaseError(f"--db {path}: is a directory, not a database file")
    if not path.parent.exists():
        raise DatabaseError(f"--db {path}: directory {path.parent} does not exist")
    engine = make_engine(path)
    try:
        migrate(engine)
    except Exception as exc:  # sqlite3.DatabaseError "file is not a database", alembic errors...
        engine.dispose()
        raise DatabaseError(f"--db {path}: cannot open or migrate the database: {exc}") from exc
    return sessionmaker(engine, expire_on_commit=False)


@contextmanager
def transaction(factory: sessionmaker[Session]) -> Iterator[Session]:
    """A session whose work is committed at the end of the block, or rolled back entirely on any error."""
    with factory() as session, session.begin():
        yield session


def open_read_only(path: Path) -> sessionmaker[Session]:
    """A session factory on the existing database at ``path`` that cannot write (``PRAGMA query_only``): for the
    stop process, which checks credentials against the app's database and changes nothing in it."""
    path = Path(path)
    if not path.is_file():
        raise DatabaseError(f"--db {path}: no database file (the app makes it before it starts the stop process)")
    engine = make_engine(path)

    @event.listens_for(engine, "connect")
    def _read_only(dbapi_conn, _record) -> None:
        cur = dbapi_conn.cursor()
        cur.execute("PRAGMA query_only=ON")
        cur.close()

    return sessionmaker(engine, expire_on_commit=False)
