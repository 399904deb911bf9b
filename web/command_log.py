"""The command log: a row written before each command goes out, completed with the vehicle's answer; read newest
first."""

from __future__ import annotations

from collections.abc import Callable, Sequence

from sqlalchemy import select, update
from sqlalchemy.orm import Session, sessionmaker

from web import models
from web.auth import now_utc

SENT = "sent"  # a row's answer until the vehicle's comes
INTERRUPTED = "interrupted (the app stopped)"


def recent(db: Session, limit: int, system_id: int | None = None) -> Sequence[models.CommandLog]:
    """The newest ``limit`` rows, newest first (of vehicle ``system_id`` only, when given)."""
    query = select(models.CommandLog).order_by(models.CommandLog.id.desc()).limit(limit)
    if system_id is not None:
        query = query.where(models.CommandLog.system_id == system_id)
    return db.scalars(query).all()


class CommandRecorder:
    """Writes log rows from any thread: ``begin`` before the command goes out, ``end`` with the answer."""

    def __init__(self, factory: sessionmaker[Session], on_change: Callable[[], None] = lambda: None) -> None:
        self._factory = factory
        self._on_change = on_change

    def begin(self, username: str, system_id: int, command: str, detail: str = "") -> int:
        with self._factory() as db, db.begin():
            row = models.CommandLog(at=now_utc(), username=username, system_id=system_id, command=command,
                                    detail=detail, ok=None, answer=SENT, latency_ms=None)  # fmt: skip
            db.add(row)
            db.flush()
            row_id = row.id
        self._on_change()
        return row_id

    def end(self, row_id: int, ok: bool, answer: str, latency_ms: float | None = None) -> None:
        with self._factory() as db, db.begin():
            row = db.get(models.CommandLog, row_id)
            if row is not None:
                row.ok, row.answer, row.latency_ms = ok, answer, latency_ms
        self._on_change()

    def close_interrupted(self) -> int:
        """At start, before anything is sent: rows a previous process left "sent" (killed before the answer, e.g.
        mid-upload) are marked failed, "interrupted (the app stopped)"; their number."""
        with self._factory() as db, db.begin():
            result = db.execute(update(models.CommandLog).where(models.CommandLog.ok.is_(None),
                                                                models.CommandLog.answer == SENT)
                                .values(ok=False, answer=INTERRUPTED))  # fmt: skip
            count = result.rowcount  # type: ignore[attr-defined]  # an UPDATE's result has it (typed as Result)
        return count

    def record(self, username: str, system_id: int, command: str, detail: str, ok: bool | None, answer: str,
               latency_ms: float | None = None) -> None:  # fmt: skip
        row_id = self.begin(username, system_id, command, detail)
        if ok is not None:
            self.end(row_id, ok, answer, latency_ms)
