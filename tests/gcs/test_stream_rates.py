"""gcs.stream_rates: plans that fit a SiK link's budget with floors, the txbuf back-off and its recovery."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.stream_rates import (
    BACKOFF_MIN_LEVEL,
    GROUP_MESSAGES,
    RECOVER_AFTER_S,
    Backoff,
    budget_bytes_s,
    frame_bytes,
    group_bytes,
    plan,
    position_hz,
)

M = mavlink
ALL_AT = lambda hz: {s: hz for s in GROUP_MESSAGES}  # noqa: E731


def test_frame_sizes_are_full_mavlink2_frames():
    assert frame_bytes(M.MAVLink_global_position_int_message) == 28 + 12
    assert frame_bytes(M.MAVLink_global_position_int_message, signed=True) == 28 + 12 + 13
    assert group_bytes(M.MAV_DATA_STREAM_POSITION) == 2 * 40


def test_five_hz_fits_a_sik_link_with_half_left_for_commands():
    p = plan(ALL_AT(5), budget_bytes_s())
    assert p.rates_hz == ALL_AT(5) and p.fits and p.level == 1.0
    assert p.bytes_s <= 57600 / 10 / 2


def test_a_slow_radio_gets_fewer_but_never_below_the_floors():
    p = plan(ALL_AT(10), budget_bytes_s(19200))
    assert p.fits and p.bytes_s <= budget_bytes_s(19200)
    assert position_hz(p) >= 3 and min(p.rates_hz.values()) >= 1
    assert position_hz(p) < 10


def test_a_budget_too_small_for_the_floors_says_so():
    p = plan(ALL_AT(5), 100.0)
    assert not p.fits and position_hz(p) == 3 and p.rates_hz[M.MAV_DATA_STREAM_EXTRA1] == 1


def test_no_budget_no_radio_every_stream_as_asked():
    assert plan(ALL_AT(20), None).rates_hz == ALL_AT(20)


def test_level_scales_down_to_the_floors():
    p = plan(ALL_AT(5), budget_bytes_s(), level=0.4)
    assert position_hz(p) == 3 and p.rates_hz[M.MAV_DATA_STREAM_EXTRA2] == 2


@pytest.mark.parametrize(("args", "match"), [((ALL_AT(5), None, 0.0), "level must be in"),
                                             (({99: 5}, None), "stream 99 at 5 Hz")])  # fmt: skip
def test_bad_plans_are_refused(args, match):
    with pytest.raises(ValueError, match=match):
        plan(*args)


def test_backoff_halves_on_a_full_buffer_and_recovers_slowly():
    b = Backoff()
    assert b.update(10, 0.0) == 0.5
    assert b.update(10, 1.0) == 0.25
    assert b.update(10, 2.0) == BACKOFF_MIN_LEVEL  # held there: every group is at its floor already
    assert b.update(40, 3.0) == BACKOFF_MIN_LEVEL
    t = 4.0
    assert b.update(100, t) == BACKOFF_MIN_LEVEL  # the good stretch starts
    assert b.update(100, t + RECOVER_AFTER_S - 0.5) == BACKOFF_MIN_LEVEL
    levels = [b.update(100, t + RECOVER_AFTER_S * k) for k in range(1, 10)]
    assert levels[0] == pytest.approx(BACKOFF_MIN_LEVEL * 1.5) and levels[-1] == 1.0
    assert levels == sorted(levels)


def test_a_middling_buffer_neither_slows_nor_recovers():
    b = Backoff()
    b.update(10, 0.0)
    assert [b.update(70, t) for t in (1.0, 10.0, 20.0)] == [0.5, 0.5, 0.5]
