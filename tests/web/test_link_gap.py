"""web.link_gap.GapLog: a gap's report from what got through: texts from the last HEARTBEAT before the loss until
the report settles after the return, MISSION_CURRENT changes, the facts before and after, the item to resume."""

from __future__ import annotations

from web.link_gap import MAX_GAPS, SETTLE_S, GapLog


def flying(log: GapLog, seq: int, t: float) -> None:
    log.heartbeat("AUTO", True, t)
    log.mission_current(seq, t)


def test_a_gap_in_a_mission():
    log = GapLog()
    flying(log, 3, 100.0)
    log.text("INFO", "Reached waypoint #2", 99.0)  # before the gap: not in it
    log.text("CRITICAL", "Failsafe: GCS heartbeat lost for 5.1 s, switching to HOLD", 101.0)  # through the fade
    log.lost(105.0)
    assert log.report(106.0)["open"] is True and log.report(106.0)["resume_item"] is None
    log.regained(140.0)
    log.heartbeat("HOLD", True, 140.0)
    log.text("INFO", "GCS Failsafe Cleared", 140.5)
    log.mission_current(3, 141.0)
    r = log.report(145.0)
    assert r["before"] == {"mode": "AUTO", "armed": True, "mission_seq": 3}
    assert r["after"] == {"mode": "HOLD", "armed": True, "mission_seq": 3}
    assert [t["text"] for t in r["texts"]] == ["Failsafe: GCS heartbeat lost for 5.1 s, switching to HOLD",
                                              "GCS Failsafe Cleared"]  # fmt: skip
    assert r["duration_s"] == 40.0 and r["started_at"] == 100.0 and r["resume_item"] == 3
    assert r["settled"] is False and r["mission_current"][0]["seq"] == 3
    log.text("INFO", "much later", 140.0 + SETTLE_S + 1)
    later = log.report(140.0 + SETTLE_S + 2)
    assert later["settled"] is True and "much later" not in [t["text"] for t in later["texts"]]


def test_no_gap_no_report_and_the_newest_gaps_are_kept():
    log = GapLog()
    assert log.report(0.0) is None
    for i in range(MAX_GAPS + 2):
        flying(log, i + 1, 100.0 * i)
        log.lost(100.0 * i + 6)
        log.regained(100.0 * i + 20)
    assert len(log.gaps) == MAX_GAPS and log.report(1e4)["before"]["mission_seq"] == MAX_GAPS + 2


def test_a_regained_without_a_loss_changes_nothing():
    log = GapLog()
    flying(log, 2, 1.0)
    log.regained(2.0)
    assert log.report(3.0) is None
