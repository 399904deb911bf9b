"""The shore's store of companion logs on real files: the same log twice writes nothing, a longer copy replaces it,
other content under its id is refused, names and ids that are not a log's never reach the disk."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from tests.web.test_companion_logs import add_steps, write_log
from web.companion_logs import CompanionLogStore, LogConflict, overlapping


def test_same_longer_and_conflicting_uploads(tmp_path: Path):
    log = write_log(tmp_path / "boat", time.time(), 5)
    short = log.path.read_text()
    meta = log.meta_path.read_text()
    store = CompanionLogStore(tmp_path / "shore")
    first, stored = store.save(1, log.path.stem, short, meta)
    assert stored and first.rows == 5 and first.id == f"sys001-{log.path.stem}"
    assert store.save(1, log.path.stem, short, meta)[1] is False
    add_steps(log, time.time(), 5, 3)
    log.close()
    longer, stored = store.save(1, log.path.stem, log.path.read_text(), meta)
    assert stored and longer.rows == 8 and [x.rows for x in store.list_logs()] == [8]
    with pytest.raises(LogConflict, match="stored with other content"):
        store.save(1, log.path.stem, short.replace("optimal", "fallback"), meta)
    found = store.find(first.id)
    assert found is not None and found[0].rows == 8
    with pytest.raises(ValueError, match="not a companion log's name"):
        store.save(1, "../../etc/passwd", short, meta)
    with pytest.raises(ValueError, match="system_id: 0"):
        store.save(0, log.path.stem, short, meta)
    assert store.find("../shore") is None and sorted(p.name for p in (tmp_path / "shore").iterdir()) == [
        f"{first.id}.csv", f"{first.id}.json"]


def test_the_trip_is_the_same_boats_longest_overlap(tmp_path: Path):
    log = write_log(tmp_path, 1000.0, 51)  # 1000 .. 1010 s
    log.close()
    summary, _ = CompanionLogStore(tmp_path / "shore").save(1, log.path.stem, log.path.read_text(), None)
    trips = [("a", 1, 990.0, 1002.0), ("b", 1, 1002.0, 1020.0), ("c", 2, 990.0, 1020.0), ("d", 1, None, 1005.0),
             ("e", 1, 1011.0, 1020.0)]  # fmt: skip
    assert overlapping(summary, trips) == "b"
    assert overlapping(summary, [t for t in trips if t[0] != "b"]) == "a"
    assert overlapping(summary, [t for t in trips if t[0] in "cde"]) is None
