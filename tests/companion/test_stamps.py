"""The flight controller's clock as the companion judges it (``autopilot.companion.samples``), pure."""

from __future__ import annotations

import pytest

from autopilot.companion.samples import REBOOT_BACKSTEP_S, REORDER_WINDOW_S, StampVerdict, judge_stamp


def test_the_first_stamp_and_newer_ones_are_new():
    assert judge_stamp(0, None, 0.0) is StampVerdict.NEW
    assert judge_stamp(12_000, 11_900, 0.1) is StampVerdict.NEW
    assert judge_stamp(12_000, 12_000, 0.0) is StampVerdict.NEW  # ATTITUDE and GLOBAL_POSITION_INT of one instant


def test_a_slightly_older_stamp_soon_after_is_a_reordered_datagram():
    assert judge_stamp(11_800, 12_000, 0.05) is StampVerdict.LATE
    assert judge_stamp(12_000 - int(REBOOT_BACKSTEP_S * 1000), 12_000, REORDER_WINDOW_S) is StampVerdict.LATE


def test_a_big_step_back_is_a_reboot_however_soon_it_arrives():
    assert judge_stamp(500, 40_000, 0.0) is StampVerdict.REBOOT


@pytest.mark.parametrize("back_ms", [1, 400, 999])
def test_a_small_step_back_after_a_silence_is_a_reboot(back_ms):
    """A quick reboot whose new clock lands just below the old one: after a silence longer than any reordering, an
    older stamp is a new boot (these were dropped as late until the new clock passed the old, and nothing said so)."""
    assert judge_stamp(30_000 - back_ms, 30_000, REORDER_WINDOW_S + 0.5) is StampVerdict.REBOOT


def test_the_merger_takes_a_quiet_reboot_as_one():
    """The merger (``SampleMerger``) on the stamps of a flight controller that was silent for 2 s and came back with
    a clock 300 ms below its old one: a reboot, used, and merging goes on from the new stamps."""
    from autopilot.companion.samples import SampleMerger

    merger, pos, att = SampleMerger(), (45.0, 10.0, 1.0, 0.5), (0.3, 0.01)
    assert merger.add(30_000, 10.0, position=pos).used
    assert not merger.add(29_900, 10.05, attitude=att).used, "soon after: a reordered datagram"
    back = merger.add(29_700, 12.0, position=pos)
    assert back.rebooted and back.used and merger.last_ms == 29_700
    assert merger.add(29_720, 12.05, attitude=att).sample is not None
