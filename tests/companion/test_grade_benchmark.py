"""The per-grade benchmark's scoring (benchmarks/bench_grades.py): the whole straight against its steady part, RMS
pooled over flights by their samples, the sea of each grade (pure: no processes)."""

import math

import pytest

from benchmarks.bench_grades import (
    GNSS_WHITE,
    GRADES,
    STEADY_SETTLE_M,
    WHOLE_SETTLE_M,
    grade_sea,
    legs_ahead,
    pooled,
)  # fmt: skip
from benchmarks.companion_flights import LEGS_NE, RATIO_SEA, Flight, errors_of


def _flight(offset_early_m: float, offset_steady_m: float) -> Flight:
    """A track from the mission's first waypoint to the first measured long leg (LEGS_NE[2] -> LEGS_NE[3], to the
    south), ``offset_early_m`` east of it until STEADY_SETTLE_M past the turn and ``offset_steady_m`` after, a point
    every metre."""
    (n0, e0), (n1, e1), (n2, _e2) = LEGS_NE[1:4]
    track = [(n0, e0)] + [(float(n), e1 + (offset_early_m if n1 - n < STEADY_SETTLE_M else offset_steady_m))
                          for n in range(int(n1), int(n2) - 1, -1)]  # fmt: skip
    return Flight("synthetic", errors_of(track), 0.0, track=tuple(track))


def test_the_steady_part_leaves_out_the_metres_after_the_turn():
    result = pooled([_flight(1.0, 0.1)])
    assert result.steady_rms_m == pytest.approx(0.1)
    # the whole straight has the 15 early metres (10-25 m past the waypoint) at 1 m
    whole = errors_of(_flight(1.0, 0.1).track, WHOLE_SETTLE_M)
    early = int(STEADY_SETTLE_M - WHOLE_SETTLE_M)
    expected = math.sqrt((early * 1.0 + (whole.straight_samples - early) * 0.01) / whole.straight_samples)
    assert result.whole_rms_m == pytest.approx(expected, rel=0.02)
    assert result.flights == 1 and result.starved == 0


def test_flights_are_pooled_by_their_samples_not_averaged():
    a, b = _flight(0.3, 0.3), _flight(0.4, 0.4)
    assert pooled([a, b]).steady_rms_m == pytest.approx(math.sqrt((0.09 + 0.16) / 2.0))


def test_legs_are_compared_on_their_steady_part_and_only_where_both_were_measured():
    # only the first measured long leg has samples: the others count in neither
    assert legs_ahead([_flight(5.0, 0.1)], [_flight(0.0, 0.2)]) == (1, 1)
    assert legs_ahead([_flight(0.0, 0.3)], [_flight(5.0, 0.2)]) == (0, 1)
    assert legs_ahead([_flight(0.0, 0.1), _flight(0.0, 0.3)], [_flight(0.0, 0.2), _flight(0.0, 0.2)]) == (1, 2)


def test_each_grade_sets_its_preset_and_an_unknown_one_is_refused():
    for grade in GRADES:
        assert f'sensors.preset="{grade}"' in grade_sea(grade)
    assert grade_sea(GNSS_WHITE) == RATIO_SEA
    with pytest.raises(ValueError, match="'survey'.*ideal, rtk, gnss, phone, gnss-white"):
        grade_sea("survey")
