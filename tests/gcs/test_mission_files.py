"""Mission files: the real files other ground stations wrote, round trips, interop with pymavlink's loader, and
the broken files users make (each error names file, line and field)."""

from __future__ import annotations

import json
import math
import struct
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink import mavwp
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.errors import GcsError, MissionFileError
from gcs.files.model import Home, MissionFormat, MissionPlan
from gcs.files.plan import dump_plan, parse_plan
from gcs.files.waypoints import dump_waypoints, parse_waypoints
from gcs.mission_compare import item_key
from gcs.mission_files import (
    MAX_MISSION_FILE_BYTES,
    dump_mission,
    load_mission,
    parse_mission,
    plan_from_items,
    save_mission,
)
from tests.gcs.sim_fixtures import sim_vehicle
from usvcore.fence import Fence
from usvcore.mission import PLAIN_FRAME, MissionItem

SHARED = Path(__file__).resolve().parents[1] / "fixtures" / "missions"
BROKEN = Path(__file__).resolve().parent / "fixtures"
SHARED_FILES = sorted(p.name for p in SHARED.iterdir() if p.suffix in {".txt", ".waypoints", ".plan"})
key = item_key  # exact, NaN == NaN: the one comparison, from gcs.mission_compare


def keys(plan: MissionPlan, *, with_current: bool = True) -> list[tuple]:
    return [key(item, with_current=with_current) for item in plan.items]


# --- the shared real files ----------------------------------------------------------------------------------
def test_all_four_shared_files_are_found():
    assert SHARED_FILES == [
        "ardurover-drive-mission.txt",
        "missionplanner-square.waypoints",
        "qgc-ardurover.plan",
        "qgc-simple-square.plan",
    ]


def test_ardurover_autotest_mission():
    plan = load_mission(SHARED / "ardurover-drive-mission.txt")
    assert plan.format is MissionFormat.WAYPOINTS
    assert plan.home == Home(40.071377, -105.229790, 1583.699951)
    assert len(plan.items) == 20 and [i.seq for i in plan.items] == list(range(20))
    speeds = [i for i in plan.items if i.command == mavlink.MAV_CMD_DO_CHANGE_SPEED]
    assert [s.seq for s in speeds] == [1, 5, 11] and [s.param2 for s in speeds] == [5.0, 1.0, 5.0]
    waypoints = [i for i in plan.mission_items if i.command == mavlink.MAV_CMD_NAV_WAYPOINT]
    assert len(waypoints) == 16 and {w.frame for w in waypoints} == {mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT}
    assert plan.items[15].z == 12669.580078  # the odd altitudes are kept; a boat ignores them
    assert plan.warnings == ()  # everything in it is something Rover flies


def test_mission_planner_square_keeps_home_current_flag():
    plan = load_mission(SHARED / "missionplanner-square.waypoints")
    assert plan.home == Home(47.660459, -122.103167, 5.21)
    assert plan.items[0].current == 1 and plan.items[0].frame == mavlink.MAV_FRAME_GLOBAL
    assert [i.command for i in plan.mission_items] == [mavlink.MAV_CMD_NAV_WAYPOINT] * 5
    assert plan.items[5].x == 47.660459 and plan.items[5].y == -122.105538


def test_qgc_ardurover_plan_home_frames_nulls_and_commands():
    plan = load_mission(SHARED / "qgc-ardurover.plan")
    assert plan.format is MissionFormat.PLAN
    assert plan.home == Home(-35.363261, 149.16523, 584.0)
    assert plan.items[0] == MissionItem(seq=0, command=16, frame=0, x=-35.363261, y=149.16523, z=584.0)
    assert [i.command for i in plan.mission_items] == [16, 16, 178, 19, 16, 16, 16, 20]
    assert [i.frame for i in plan.mission_items] == [3, 0, 2, 3, 3, 3, 3, 2]
    assert math.isnan(plan.items[1].param4) and plan.items[1].x == -35.3497863  # null yaw -> NaN
    assert (plan.items[3].param1, plan.items[3].param2, plan.items[3].param3) == (1.0, 5.0, -1.0)
    assert plan.items[4].param1 == 20.0  # LOITER_TIME 20 s
    assert plan.cruise_speed_m_s == 15.0 and plan.hover_speed_m_s == 5.0
    assert plan.warnings == ()


def test_qgc_simple_square_warns_about_takeoff_and_px4():
    plan = load_mission(SHARED / "qgc-simple-square.plan")
    assert [i.command for i in plan.mission_items] == [22, 16, 16, 16, 16]
    assert any("PX4" in w and "firmwareType 12" in w for w in plan.warnings)
    takeoff = [w for w in plan.warnings if "NAV_TAKEOFF" in w]
    assert len(takeoff) == 1
    assert "item 1" in takeoff[0] and "skipped" in takeoff[0] and "qgc-simple-square.plan:15" in takeoff[0]


# --- round trips --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", SHARED_FILES)
@pytest.mark.parametrize("fmt", list(MissionFormat))
def test_parse_dump_parse_keeps_every_item(name, fmt):
    original = load_mission(SHARED / name)
    again = parse_mission(dump_mission(original, fmt), f"again-{name}", fmt)
    # .plan has no CURRENT column: the flag on Mission Planner's home row is the one field it cannot carry
    same_format = fmt is original.format
    assert keys(again, with_current=same_format) == keys(original, with_current=same_format)
    assert again.home == original.home
    if same_format:  # and writing it again gives the same text
        assert dump_mission(again, fmt) == dump_mission(original, fmt)


@pytest.mark.parametrize("name", [n for n in SHARED_FILES if n.endswith(".plan")])
def test_plan_to_waypoints_to_plan_keeps_items(name, tmp_path):
    original = load_mission(SHARED / name)
    save_mission(original, tmp_path / "converted.waypoints")
    converted = load_mission(tmp_path / "converted.waypoints")
    save_mission(converted, tmp_path / "back.plan")
    back = load_mission(tmp_path / "back.plan")
    assert converted.format is MissionFormat.WAYPOINTS and back.format is MissionFormat.PLAN
    assert keys(back) == keys(converted) == keys(original)
    assert back.home == original.home


def test_survey_complex_item_expands_and_jump_follows_dojumpid(tmp_path):
    plan = load_mission(BROKEN / "survey.plan")
    assert [i.command for i in plan.items] == [16, 16, 16, 16, 16, 16, 177, 20]
    jump = plan.items[6]
    assert jump.param1 == 3.0 and jump.param2 == 2.0  # doJumpId 11 is the survey's second item, seq 3
    assert (plan.items[3].x, plan.items[3].y) == (47.3910, 8.5450)
    assert any("ComplexItem 'survey' expanded into its 4 items (seq 2..5)" in w for w in plan.warnings)
    assert plan.fence.polygons[0].vertices == ((47.39, 8.54), (47.40, 8.54), (47.40, 8.55))  # QGC's geoFence
    back = load_mission(save_mission(plan, tmp_path / "survey.plan"))
    assert keys(back) == keys(plan) and back.fence == plan.fence
    with pytest.raises(MissionFileError, match="cannot hold the plan's geofence"):  # it would be lost
        save_mission(plan, tmp_path / "survey.waypoints")
    assert not (tmp_path / "survey.waypoints").exists()
    back = load_mission(save_mission(replace(plan, fence=Fence()), tmp_path / "survey.waypoints"))
    assert keys(back) == keys(plan)


def test_crlf_bom_trailing_whitespace_spaces_and_comments_read_like_the_clean_file():
    clean = (SHARED / "missionplanner-square.waypoints").read_text()
    rows = clean.splitlines()
    messy = "\ufeff" + rows[0] + "  \r\n# written by hand\r\n\r\n"
    messy += "\r\n".join(row.replace("\t", "  ", 2) + " \t" for row in rows[1:]) + "\r\n"
    assert keys(parse_waypoints(messy, "messy")) == keys(parse_waypoints(clean, "clean"))


def test_crlf_output_on_request_and_both_line_ends_read_back():
    plan = load_mission(SHARED / "ardurover-drive-mission.txt")
    crlf = dump_waypoints(plan, newline="\r\n")
    assert crlf.count("\r\n") == 21 and "\n" not in crlf.replace("\r\n", "")
    assert keys(parse_waypoints(crlf)) == keys(plan)
    with pytest.raises(ValueError, match="newline must be"):
        dump_waypoints(plan, newline="\r")


def test_written_waypoints_use_tabs_and_mavproxy_decimals():
    text = dump_waypoints(load_mission(SHARED / "qgc-ardurover.plan"))
    lines = text.splitlines()
    assert lines[0] == "QGC WPL 110"
    assert lines[2].split("\t") == [
        "1", "0", "3", "16", "0.000000", "0.000000", "0.000000", "nan",
        "-35.34978630", "149.18175320", "0.000000", "1",
    ]  # fmt: skip


def test_written_plan_has_what_qgroundcontrol_requires():
    document = json.loads(dump_plan(load_mission(SHARED / "missionplanner-square.waypoints")))
    assert document["fileType"] == "Plan" and document["version"] == 1
    assert document["geoFence"] == {"circles": [], "polygons": [], "version": 2}
    assert document["rallyPoints"] == {"points": [], "version": 2}
    mission = document["mission"]
    assert mission["version"] == 2 and mission["firmwareType"] == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert mission["vehicleType"] == mavlink.MAV_TYPE_SURFACE_BOAT
    assert mission["plannedHomePosition"] == [47.660459, -122.103167, 5.21]
    assert mission["cruiseSpeed"] > 0 and mission["hoverSpeed"] > 0
    first = mission["items"][0]
    assert first["type"] == "SimpleItem" and first["doJumpId"] == 1 and first["AltitudeMode"] == 1
    assert first["params"] == [0, 0, 0, 0, 47.661298, -122.103274, 100]


lat_e7 = st.integers(-900_000_000, 900_000_000)
lon_e7 = st.integers(-1_800_000_000, 1_800_000_000)
float32 = st.floats(width=32, allow_infinity=False, allow_nan=True)
hold_s = st.floats(0.0, 65535.0, width=32) | st.just(math.nan)  # NAV_WAYPOINT param1's range (usvcore.mission)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(lat_e7, lon_e7, hold_s, float32, st.sampled_from([0, 3])), min_size=1, max_size=6))
def test_mission_item_int_positions_and_float32_params_round_trip_exactly(rows):
    """What a vehicle sends (1e-7 degree integers, float32 params) survives both formats bit for bit."""
    home = Home(rows[0][0] / 1e7, rows[0][1] / 1e7, 10.0)
    items = [MissionItem(seq=0, command=16, frame=0, x=home.lat_deg, y=home.lon_deg, z=10.0)]
    for seq, (lat, lon, p1, alt, frame) in enumerate(rows, start=1):
        items.append(MissionItem(seq=seq, command=16, frame=frame, param1=p1, x=lat / 1e7, y=lon / 1e7, z=alt))
    plan = MissionPlan(items=tuple(items), home=home)
    for fmt in MissionFormat:
        back = parse_mission(dump_mission(plan, fmt), fmt=fmt)
        assert keys(back) == keys(plan)
        assert [i.int_xy() for i in back.items] == [i.int_xy() for i in plan.items]


# --- interop with pymavlink's (MAVProxy's) waypoint loader ---------------------------------------------------
def test_pymavlink_mavwp_reads_what_we_write(tmp_path):
    plan = load_mission(SHARED / "qgc-ardurover.plan")
    path = save_mission(plan, tmp_path / "ours.waypoints")
    loader = mavwp.MAVWPLoader()
    assert loader.load(str(path)) == len(plan.items)
    theirs = [MissionItem.from_message(loader.wp(i)) for i in range(loader.count())]
    assert [key(i) for i in theirs] == keys(plan)


@pytest.mark.parametrize("name", ["ardurover-drive-mission.txt", "missionplanner-square.waypoints"])
def test_we_read_what_pymavlink_mavwp_writes(name, tmp_path):
    loader = mavwp.MAVWPLoader()
    loader.load(str(SHARED / name))
    loader.save(str(tmp_path / "mavproxy.waypoints"))
    ours = load_mission(tmp_path / "mavproxy.waypoints")
    assert keys(ours) == [key(MissionItem.from_message(loader.wp(i))) for i in range(loader.count())]


# --- broken files -------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("name", "line", "field", "reason"),
    [
        ("bad-header.waypoints", 1, "header", "bad header 'QGC WLP 110': expected 'QGC WPL 110'"),
        ("wrong-columns.waypoints", 4, "columns", "expected 12 tab-separated columns"),
        ("nan-latitude.waypoints", 3, "column 9 X/LAT", "latitude nan is not a number in [-90, 90]"),
        ("out-of-range.waypoints", 4, "column 10 Y/LON", "longitude 237.898142 is not a number in [-180, 180]"),
        ("unknown-command.waypoints", 3, "column 4 COMMAND", "unknown command id 12345"),
        # issue 8 regressions: accepted before, and the simulator then crashed on them in AUTO
        ("do-jump-nan-repeat.waypoints", 4, "column 6 PARAM2", "param2 (repeat count (-1: for ever)) is NaN"),
        ("local-ned-nan.waypoints", 3, "column 9 X/LAT", "x (position in the item's local frame) is NaN"),
        ("syntax-error.plan", 12, None, "JSON syntax error at column 13: Expecting ',' delimiter"),
        ("null-latitude.plan", 12, "mission.items[1].params[4]", "latitude nan is not a number"),
        ("complex-unsupported.plan", 12, "mission.items[1]", "ComplexItem 'fw_landing_pattern' is not supported"),
    ],
)
def test_broken_fixture_files(name, line, field, reason):
    path = BROKEN / name
    with pytest.raises(MissionFileError) as info:
        load_mission(path)
    error = info.value
    assert (error.path, error.line, error.field) == (str(path), line, field)
    assert reason in error.reason
    assert str(error).startswith(f"{path}:{line}: ")


ROW0 = "0\t1\t0\t16\t0\t0\t0\t0\t47.660459\t-122.103167\t5.21\t1"
ROW1 = "1\t0\t3\t16\t0\t0\t0\t0\t47.661298\t-122.103274\t100\t1"


def row(**columns) -> str:
    fields = ROW1.split("\t")
    names = ["index", "current", "frame", "command", "p1", "p2", "p3", "p4", "lat", "lon", "alt", "auto"]
    for name, value in columns.items():
        fields[names.index(name)] = str(value)
    return "\t".join(fields)


@pytest.mark.parametrize(
    ("text", "line", "field", "reason"),
    [
        ("", None, None, "file is empty"),
        ("\n  \n", None, None, "file is empty"),
        ("QGC WPL 110\n", None, None, "no mission items after the header"),
        ("QGC WPL 100\n" + ROW0, 1, "header", "unsupported version 'QGC WPL 100'"),
        (f"QGC WPL 110\n{ROW0}\n{row(lat='47,66')}", 3, "column 9 X/LAT", "'47,66' is not a number"),
        (f"QGC WPL 110\n{ROW0}\n{row(command='16.5')}", 3, "column 4 COMMAND", "'16.5' is not an integer"),
        (f"QGC WPL 110\n{ROW0}\n{row(p2='inf')}", 3, "column 6 PARAM2", "'inf' is not finite"),
        (f"QGC WPL 110\n{ROW0}\n{row(lat=-91)}", 3, "column 9 X/LAT", "latitude -91.0 is not a number in [-90, 90]"),
        (f"QGC WPL 110\n{ROW0}\n{row(lon='nan')}", 3, "column 10 Y/LON", "longitude nan"),
        (f"QGC WPL 110\n{ROW0}\n{row(frame=99)}", 3, "column 3 FRAME", "unknown MAV_FRAME 99"),
        (f"QGC WPL 110\n{ROW0}\n{row(current=2)}", 3, "column 2 CURRENT", "2 must be 0 or 1"),
        (f"QGC WPL 110\n{ROW0}\n{row(auto=7)}", 3, "column 12 AUTOCONTINUE", "7 must be 0 or 1"),
        (f"QGC WPL 110\n{ROW0}\n{row(index=0)}", 3, "column 1 INDEX", "duplicate index 0 (also on line 2)"),
        (f"QGC WPL 110\n{ROW0}\n{row(index=2)}", 3, "column 1 INDEX", "index 2 out of order: expected 1"),
        (f"QGC WPL 110\n{ROW0}\n{row(command=177, p1=5)}", 3, "column 5 PARAM1", "DO_JUMP target 5 is not an item"),
        (f"QGC WPL 110\n{ROW0}\n{ROW1}\t0", 3, "columns", "found 13"),
    ],
)
def test_broken_waypoints_name_line_and_field(text, line, field, reason):
    with pytest.raises(MissionFileError) as info:
        parse_waypoints(text, "m.waypoints")
    assert (info.value.line, info.value.field) == (line, field)
    assert reason in info.value.reason and str(info.value).startswith("m.waypoints")


def plan_text(items: str, home: str = "[47.39, 8.54, 488]", extra: str = "") -> str:
    return (
        '{"fileType": "Plan", "version": 1, "geoFence": {}, "rallyPoints": {},\n'
        f' "mission": {{"version": 2, "firmwareType": 3, "plannedHomePosition": {home}, {extra}\n'
        f'  "items": [\n{items}\n]}}}}'
    )


def simple(params: str = "[0, 0, 0, null, 47.4, 8.55, 0]", command: int | str = 16, jump_id: int = 1, **more) -> str:
    extra = "".join(f', "{k}": {v}' for k, v in more.items())
    return (
        f'{{"type": "SimpleItem", "autoContinue": true, "command": {command}, "frame": 3, '
        f'"doJumpId": {jump_id}, "params": {params}{extra}}}'
    )


@pytest.mark.parametrize(
    ("text", "line", "field", "reason"),
    [
        ("", None, None, "file is empty"),
        ("[1, 2]", None, None, "top level is an array"),
        ('{"fileType": "Mission", "version": 1}', 1, "fileType", "'Mission': a .plan file has fileType 'Plan'"),
        ('{"fileType": "Plan", "version": 2}', 1, "version", "plan file version 2 is not supported"),
        ('{"fileType": "Plan", "version": 1}', 1, "mission", "missing"),
        ('{"fileType": "Plan",\n "version": 1,,}', 2, None, "JSON syntax error at column 15: Expecting property name"),
        (plan_text(simple(params="[0, 0, 0, 0, 47.4, 8.55]")), 4, "mission.items[0].params", "has 6 values"),
        (plan_text(simple(params='[0, "0", 0, 0, 47.4, 8.55, 0]')), 4, "mission.items[0].params[1]", "a string"),
        (plan_text(simple(command=12345)), 4, "mission.items[0].command", "unknown command id 12345"),
        (plan_text(simple(command='"16"')), 4, "mission.items[0].command", "a string where an integer"),
        (plan_text(simple(params="[0, 0, 0, 0, 47.4, 1e999, 0]")), 4, "mission.items[0].params[5]", "not finite"),
        (plan_text(simple(params=f"[0, {10**400}, 0, 0, 47.4, 8.55, 0]")), 4, "mission.items[0].params[1]", "finite"),
        (plan_text(simple(params=f"[0, {'9' * 5000}, 0, 0, 47.4, 8.55, 0]")), None, None, "JSON cannot be read"),
        ("[" * 100_000, None, None, "nested too deeply"),
        (plan_text(simple(), home="[95, 8.54, 0]"), 2, "mission.plannedHomePosition", "latitude 95.0"),
        (plan_text(simple(), home="[47, 8.54]"), 2, "mission.plannedHomePosition", "has 2 values"),
        (plan_text('{"type": "Waypoint"}'), 4, "mission.items[0].type", "unknown item type 'Waypoint'"),
        (plan_text("3"), 2, "mission.items[0]", "an integer where a mission item object was expected"),
        (
            plan_text(simple() + ",\n" + simple(jump_id=1)),
            5,
            "mission.items[1].doJumpId",
            "1 is used twice (also mission.items[0])",
        ),
        (
            plan_text(simple() + ",\n" + simple(command=177, jump_id=2, params="[9, 1, 0, 0, 0, 0, 0]")),
            5,
            "mission.items[1].params[0]",
            "DO_JUMP target doJumpId 9 matches no item",
        ),
    ],
)
def test_broken_plans_name_line_and_field(text, line, field, reason):
    with pytest.raises(MissionFileError) as info:
        parse_plan(text, "m.plan")
    assert (info.value.line, info.value.field) == (line, field)
    assert reason in info.value.reason and str(info.value).startswith("m.plan")


def test_plan_altitude_field_disagreeing_with_params_is_reported():
    plan = parse_plan(plan_text(simple(Altitude=25, AltitudeMode=1)), "m.plan")
    assert plan.items[1].z == 0.0
    assert any("Altitude 25 differs from params[6] 0" in w for w in plan.warnings)


def test_rover_unsupported_command_is_kept_with_a_warning():
    camera = row(command=mavlink.MAV_CMD_DO_DIGICAM_CONTROL, lat=0, lon=0)
    plan = parse_waypoints(f"QGC WPL 110\n{ROW0}\n{camera}", "cam.waypoints")
    assert plan.items[1].command == mavlink.MAV_CMD_DO_DIGICAM_CONTROL
    assert plan.warnings == ("cam.waypoints:3: item 1 DO_DIGICAM_CONTROL: not a Rover command: skipped with a warning",)


def test_mission_planner_command_zero_home_row_reads_as_waypoint():
    plan = parse_waypoints(f"QGC WPL 110\n{ROW0.replace(chr(9) + '16' + chr(9), chr(9) + '0' + chr(9), 1)}\n{ROW1}")
    assert plan.items[0].command == mavlink.MAV_CMD_NAV_WAYPOINT and plan.home is not None
    assert any("command 0" in w for w in plan.warnings)


def test_first_row_that_is_not_home_is_kept_and_said():
    plan = parse_waypoints(f"QGC WPL 110\n{row(index=0, command=178, frame=2, lat=0, lon=0)}\n{row()}", "m")
    assert plan.home is None and len(plan.items) == 2
    assert any("row 0 is not a home position" in w for w in plan.warnings)
    back = parse_plan(dump_plan(plan))  # a .plan needs a home: the first waypoint's position stands in
    assert [i.command for i in back.mission_items] == [178, 16]


# --- file handling ------------------------------------------------------------------------------------------
def test_fifty_megabyte_file_is_refused_before_parsing(tmp_path):
    path = tmp_path / "huge.waypoints"
    line = (ROW1 + "\n").encode()
    with path.open("wb") as f:
        f.write(b"QGC WPL 110\n")
        chunk = line * (1024 * 1024 // len(line))
        for _ in range(50):
            f.write(chunk)
    assert path.stat().st_size > 50 * 1e6 * 0.99
    with pytest.raises(MissionFileError, match=r"file is 5\d\.\d MB, over the 10\.0 MB limit") as info:
        load_mission(path)
    assert info.value.path == str(path) and info.value.line is None
    assert MAX_MISSION_FILE_BYTES == 10_000_000


def test_missing_directory_and_non_utf8_files(tmp_path):
    with pytest.raises(MissionFileError, match="mission file not found"):
        load_mission(tmp_path / "none.plan")
    with pytest.raises(MissionFileError, match="is a directory"):
        load_mission(tmp_path)
    latin = tmp_path / "latin.waypoints"
    latin.write_bytes(b"QGC WPL 110\n" + ROW0.encode() + b"\n# caf\xe9\n")
    with pytest.raises(MissionFileError, match=r"latin.waypoints:3: not UTF-8 text \(byte 0xe9\)"):
        load_mission(latin)


def test_format_comes_from_content_then_extension(tmp_path):
    plan_as_txt = tmp_path / "from-qgc.txt"
    plan_as_txt.write_text((SHARED / "qgc-ardurover.plan").read_text())
    assert load_mission(plan_as_txt).format is MissionFormat.PLAN
    broken_plan = tmp_path / "broken.plan"
    broken_plan.write_text("not json at all")
    with pytest.raises(MissionFileError, match="JSON syntax error"):
        load_mission(broken_plan)


def test_save_is_atomic_and_keeps_the_old_file_on_failure(tmp_path):
    plan = load_mission(SHARED / "missionplanner-square.waypoints")
    path = tmp_path / "mission.plan"
    save_mission(plan, path)
    before = path.read_text()
    assert path.stat().st_mode & 0o777 == 0o644
    bad = MissionPlan(items=(MissionItem(seq=0, command=16, frame=0, x=1.0, y=2.0, z=float("inf")),))
    with pytest.raises(MissionFileError, match="item 0 z / altitude: .* inf, not a finite number; nothing written"):
        save_mission(bad, path)  # an item the reader would refuse: nothing replaces the good file
    assert path.read_text() == before
    assert [p.name for p in tmp_path.iterdir()] == ["mission.plan"]
    with pytest.raises(MissionFileError, match="cannot write"):
        save_mission(plan, tmp_path / "no-such-dir" / "m.plan")


def test_items_built_in_code_with_int_fields_are_written():
    items = (
        MissionItem(seq=0, command=16, frame=0, x=45, y=126, z=0),
        MissionItem(seq=1, command=mavlink.MAV_CMD_DO_CHANGE_SPEED, frame=2, param1=1, param2=3),
    )
    plan = MissionPlan(items=items, home=Home(45, 126, 0))
    for fmt in MissionFormat:
        assert keys(parse_mission(dump_mission(plan, fmt), fmt=fmt)) == keys(plan)


def test_plan_invariants_are_checked():
    with pytest.raises(ValueError, match=r"items\[1\] has seq 5"):
        MissionPlan(items=(MissionItem(seq=0, command=16), MissionItem(seq=5, command=16)))
    with pytest.raises(ValueError, match="items\\[0\\] must be the home item"):
        MissionPlan(items=(MissionItem(seq=0, command=16, x=1.0, y=1.0),), home=Home(2.0, 2.0, 0.0))


def test_file_errors_belong_to_the_gcs_family():
    with pytest.raises(GcsError):
        parse_waypoints("nonsense", "x")


# --- interop with MAVSDK's importers (an independent C++ reader, run in its own process) ----------------------
MAVSDK_IMPORT = Path(__file__).resolve().parent / "mavsdk_mission_import.py"


def as_float32(value: float) -> float | str:
    return "NaN" if math.isnan(value) else struct.unpack("<f", struct.pack("<f", value))[0]


def wire_key(item: MissionItem) -> tuple:
    """What reaches a vehicle in MISSION_ITEM_INT: plain frame, 1e-7 degree integers, float32 params."""
    x, y = item.int_xy()
    params = (item.param1, item.param2, item.param3, item.param4, item.z)
    return (item.seq, PLAIN_FRAME.get(item.frame, item.frame), item.command, x, y, *map(as_float32, params))


def mavsdk_wire_key(entry: dict) -> tuple:
    params = [math.nan if entry[f] is None else entry[f] for f in ("param1", "param2", "param3", "param4", "z")]
    frame = PLAIN_FRAME.get(entry["frame"], entry["frame"])
    return (entry["seq"], frame, entry["command"], entry["x"], entry["y"], *map(as_float32, params))


@pytest.fixture(scope="module")
def mavsdk_imports(tmp_path_factory):
    """Our .plan and .waypoints output for every shared file, imported by MAVSDK 4.1 as an ArduPilot GCS would."""
    out = tmp_path_factory.mktemp("mavsdk")
    ours, argv = {}, []
    for name in SHARED_FILES:
        plan = load_mission(SHARED / name)
        ours[name] = plan
        argv += ["qgc", str(save_mission(plan, out / f"{name}.plan"))]
        argv += ["mp", str(save_mission(plan, out / f"{name}.waypoints"))]
    done = subprocess.run(
        [sys.executable, str(MAVSDK_IMPORT), *argv], capture_output=True, text=True, timeout=60, check=False
    )
    assert done.returncode == 0, done.stderr[-2000:]
    results = {Path(r["file"]).name: r for r in map(json.loads, done.stdout.splitlines())}
    return ours, results


@pytest.mark.parametrize("name", SHARED_FILES)
def test_mavsdk_reads_our_plan_files_as_we_do(mavsdk_imports, name):
    ours, results = mavsdk_imports
    result = results[f"{name}.plan"]
    assert "error" not in result, result
    # MAVSDK's ArduPilot import puts plannedHomePosition at seq 0, as we do (it marks item 1 current; we do not)
    assert [mavsdk_wire_key(e) for e in result["items"]] == [wire_key(i) for i in ours[name].items]


@pytest.mark.parametrize("name", SHARED_FILES)
def test_mavsdk_reads_our_waypoints_rows_as_we_do(mavsdk_imports, name):
    ours, results = mavsdk_imports
    items = results[f"{name}.waypoints"]["items"]
    # MAVSDK 4.1's Mission Planner import keeps row 0 AND puts another home in front of it; the rows match ours
    assert len(items) == len(ours[name].items) + 1
    shifted = [{**e, "seq": e["seq"] - 1} for e in items[1:]]
    assert [mavsdk_wire_key(e) for e in shifted] == [wire_key(i) for i in ours[name].items]


# --- through a vehicle: file -> upload -> download -> file, against the bundled simulator (real process, UDP) --
def test_plan_from_items_takes_home_from_item_zero_and_format_from_path():
    items = load_mission(SHARED / "qgc-ardurover.plan").items
    plan = plan_from_items(items, path="x.plan")
    assert plan.home == Home(-35.363261, 149.16523, 584.0) and plan.format is MissionFormat.PLAN
    no_home = plan_from_items([MissionItem(seq=0, command=mavlink.MAV_CMD_DO_CHANGE_SPEED, frame=2)], path="x.txt")
    assert no_home.home is None and no_home.format is MissionFormat.WAYPOINTS
    assert plan_from_items([]).items == ()


def test_shared_files_survive_upload_download_and_save_through_the_simulator(tmp_path):
    with sim_vehicle() as (vehicle, _sim):
        for name in SHARED_FILES:
            original = load_mission(SHARED / name)
            vehicle.missions.upload(list(original.items), verify=True)
            downloaded = vehicle.missions.download()
            # the vehicle keeps every item; item 0 becomes its own home (ArduPilot semantics)
            assert [wire_key(i) for i in downloaded[1:]] == [wire_key(i) for i in original.items[1:]], name
            for suffix in (".waypoints", ".plan"):
                saved = load_mission(
                    save_mission(plan_from_items(downloaded, path=f"x{suffix}"), tmp_path / f"d{suffix}")
                )
                assert [wire_key(i) for i in saved.items] == [wire_key(i) for i in downloaded], (name, suffix)


# --- geoFence and rallyPoints ----------------------------------------------------------------------------------
def test_plan_geofence_and_rally_points_are_read_and_written_as_qgc_does(tmp_path):
    plan = load_mission(BROKEN / "fence-rally.plan")  # QGroundControl's layout, as its GeoFenceController saves
    assert [p.inclusion for p in plan.fence.polygons] == [True]
    assert plan.fence.polygons[0].vertices[2] == (45.7760, 126.6800)
    (circle,) = plan.fence.circles
    assert (circle.lat_deg, circle.lon_deg, circle.radius_m, circle.inclusion) == (45.7752, 126.6788, 15.5, False)
    assert [(r.lat_deg, r.lon_deg, r.alt_m) for r in plan.rally] == [(45.7735, 126.6765, 5.0), (45.7755, 126.6795, 5.0)]
    assert not plan.warnings
    written = save_mission(plan, tmp_path / "back.plan")
    document = json.loads(written.read_text())
    assert document["geoFence"]["version"] == 2 and document["rallyPoints"]["version"] == 2
    assert document["geoFence"]["circles"][0] == {"circle": {"center": [45.7752, 126.6788], "radius": 15.5},
                                                  "inclusion": False, "version": 1}  # fmt: skip
    assert document["geoFence"]["polygons"][0]["polygon"][0] == [45.773, 126.676]
    assert document["rallyPoints"]["points"][1] == [45.7755, 126.6795, 5]
    back = load_mission(written)
    assert (back.fence, back.rally, keys(back)) == (plan.fence, plan.rally, keys(plan))


def _fence_text(fence: str = '"polygons": [], "circles": []', rally: str = '"points": []') -> str:
    original = (BROKEN / "fence-rally.plan").read_text()
    document = json.loads(original)
    document["geoFence"] = "@FENCE@"
    document["rallyPoints"] = "@RALLY@"
    text = json.dumps(document, indent=4)
    return text.replace('"@FENCE@"', '{\n"version": 2,\n' + fence + "\n}").replace(
        '"@RALLY@"', '{\n"version": 2,\n' + rally + "\n}"
    )


@pytest.mark.parametrize(
    ("fence", "rally", "field", "words"),
    [
        ('"polygons": [{"inclusion": true, "version": 1,\n"polygon": [[45.77, 126.67], [45.78, 126.67]]}]',
         '"points": []',
         "geoFence.polygons[0].polygon", "2 vertices, a polygon needs at least 3"),
        ('"polygons": [{"inclusion": true, "version": 1,\n"polygon": [[45.77, 126.67], [95, 126.6], [45.78, 126.6]]}]',
         '"points": []', "geoFence.polygons[0].polygon[1]", "latitude 95"),
        ('"polygons": [{"inclusion": true, "version": 1,\n"polygon": [[45.77, 126.67], [45.77], [45.78, 126.68]]}]',
         '"points": []', "geoFence.polygons[0].polygon[1]", "[lat, lon]"),
        ('"polygons": [{"version": 1,\n"polygon": [[45.77, 126.67], [45.77, 126.68], [45.78, 126.68]]}]',
         '"points": []',
         "geoFence.polygons[0].inclusion", "missing"),
        ('"circles": [{"inclusion": false, "version": 1,\n"circle": {"center": [45.77, 126.67], "radius": 0}}]',
         '"points": []', "geoFence.circles[0].circle.radius", "must be a number of metres > 0"),
        ('"circles": [{"inclusion": false, "version": 1,\n"circle": {"center": [45.77, 226.67], "radius": 5}}]',
         '"points": []', "geoFence.circles[0].circle.center", "longitude 226.67"),
        ('"circles": []', '"points": [[45.77, 126.67, 0], [45.77, null, 0]]', "rallyPoints.points[1][1]",
         "null where a number was expected"),
        ('"circles": []', '"points": [[45.77, 126.67, 0], [-91, 126.0, 0]]', "rallyPoints.points[1]", "latitude -91"),
    ],
)  # fmt: skip
def test_a_malformed_geofence_or_rally_list_is_refused_naming_line_and_field(tmp_path, fence, rally, field, words):
    path = tmp_path / "bad.plan"
    path.write_text(_fence_text(fence, rally))
    with pytest.raises(MissionFileError) as caught:
        load_mission(path)
    assert caught.value.field == field, caught.value
    assert words in caught.value.reason and caught.value.line is not None and caught.value.line > 1
    assert str(caught.value).startswith(f"{path}:{caught.value.line}: {field}: ")
