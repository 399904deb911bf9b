"""The companion log's format, shared by the companion and the shore app: every bad input named by line or field."""

from __future__ import annotations

import pytest

from usvcore.engagement_log import (
    COLUMNS,
    Columns,
    frame_of,
    parse_log,
    parse_meta,
    path_length_m,
    route_distance_m,
    route_of,
)

ROW = "1766500000.000000,1000.000000,0,1,0,0.5,1.5,1,2,1,2,0.05,0.1,3,optimal,0,0.5"


def test_a_log_parses_to_columns_and_bad_lines_are_named():
    columns = parse_log(f"{','.join(COLUMNS)}\n{ROW}\n{ROW}\n", "x.csv")
    assert columns["wall_time_s"] == [1766500000.0, 1766500000.0] and columns["status"] == ["optimal", "optimal"]
    with pytest.raises(ValueError, match=r"^x.csv: line 1: not a companion log"):
        parse_log("a,b\n1,2\n", "x.csv")
    with pytest.raises(ValueError, match=r"^x.csv: line 3: 16 fields, expected 17$"):
        parse_log(f"{','.join(COLUMNS)}\n{ROW}\n{ROW.rsplit(',', 1)[0]}\n", "x.csv")
    with pytest.raises(ValueError, match=r"^x.csv: line 2: command 'fast' is not a number$"):
        parse_log(f"{','.join(COLUMNS)}\n{ROW.replace(',3,optimal', ',fast,optimal')}\n", "x.csv")


def test_the_sidecar_path_and_frame_are_checked():
    meta = parse_meta('{"path": [[0, 0, [1]], [30, 40, [2]]], "frame": [45.7, 126.6]}', "x.json")
    assert route_of(meta, "x.json") == [(0.0, 0.0), (30.0, 40.0)] and path_length_m(route_of(meta, "x.json")) == 50
    assert frame_of(meta, "x.json") == (45.7, 126.6) and frame_of({}, "x.json") is None and route_of({}, "x") == []
    with pytest.raises(ValueError, match=r"^x.json: not a JSON object$"):
        parse_meta("[1]", "x.json")
    with pytest.raises(ValueError, match=r"^x.json: not readable JSON"):
        parse_meta("{", "x.json")
    with pytest.raises(ValueError, match=r"^x.json: path\[1\]: expected \[north_m, east_m, sources\]"):
        route_of({"path": [[0, 0, []], ["a", 1, []]]}, "x.json")
    with pytest.raises(ValueError, match=r"^x.json: frame: expected \[lat_deg, lon_deg\]"):
        frame_of({"frame": [95, 0]}, "x.json")


def test_distance_along_the_route_follows_the_target_leg():
    route = [(0.0, 0.0), (60.0, 0.0), (60.0, 40.0), (60.0, 40.0)]  # 100 m, a zero-length last leg
    steps = [(-3.0, 4.0, 0), (10.0, 2.0, 1), (-5.0, 0.0, 1), (70.0, 1.0, 1), (58.0, 15.0, 2), (61.0, 45.0, 2),
             (60.0, 40.0, 3), (1.0, 1.0, 4), (float("nan"), 0.0, 1)]  # fmt: skip
    columns: Columns = {"north_m": [s[0] for s in steps], "east_m": [s[1] for s in steps],
                        "target_index": [float(s[2]) for s in steps]}  # fmt: skip
    got = route_distance_m(route, columns)
    assert got == pytest.approx([-5.0, 10.0, 0.0, 60.0, 75.0, 100.0, 100.0, None, None], nan_ok=False)
    assert route_distance_m([], columns)[:2] == [None, None]
