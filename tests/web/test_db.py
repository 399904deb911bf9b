"""The store: Alembic's migrated schema is the models' schema, WAL mode, reopening keeps data, a bad file is named."""

from __future__ import annotations

import sqlite3
from contextlib import closing
from pathlib import Path

import pytest
from alembic.autogenerate import compare_metadata
from alembic.config import Config
from alembic.migration import MigrationContext
from alembic.script import ScriptDirectory

from web import models
from web.auth import create_user, now_utc
from web.db import MIGRATIONS, DatabaseError, open_database, transaction


def test_migrated_schema_matches_the_models(tmp_path: Path):
    factory = open_database(tmp_path / "a.sqlite3")
    with factory.kw["bind"].connect() as conn:
        diff = compare_metadata(MigrationContext.configure(conn), models.Base.metadata)
    assert diff == []


def test_wal_mode_and_head_revision_recorded(tmp_path: Path):
    path = tmp_path / "a.sqlite3"
    open_database(path)
    with closing(sqlite3.connect(path)) as conn:
        assert conn.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
        (revision,) = conn.execute("SELECT version_num FROM alembic_version").fetchone()
    cfg = Config()
    cfg.set_main_option("script_location", str(MIGRATIONS))
    assert revision == ScriptDirectory.from_config(cfg).get_current_head()


def test_reopening_migrates_nothing_away(tmp_path: Path):
    path = tmp_path / "a.sqlite3"
    with transaction(open_database(path)) as db:
        create_user(db, "old", "password-123", "viewer")
        db.add(models.Mission(name="kept", created_at=now_utc(), deleted=False))
    with transaction(open_database(path)) as db:
        assert db.query(models.User).one().username == "old"
        assert db.query(models.Mission).one().name == "kept"


@pytest.mark.parametrize("content", [b"this is not a database at all" * 100, b"\x00" * 5000])
def test_a_file_that_is_not_a_database_is_named(tmp_path: Path, content: bytes):
    path = tmp_path / "bad.sqlite3"
    path.write_bytes(content)
    with pytest.raises(DatabaseError, match="bad.sqlite3"):
        open_database(path)


def test_directory_or_missing_parent_is_named(tmp_path: Path):
    with pytest.raises(DatabaseError, match="is a directory"):
        open_database(tmp_path)
    with pytest.raises(DatabaseError, match="does not exist"):
        open_database(tmp_path / "nope" / "a.sqlite3")
