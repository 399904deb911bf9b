"""``usvcore.mission``: one description per mission command (COMMAND_SPECS), the check a vehicle makes on upload
(``check_item``, naming the refused field as MAV_MISSION_INVALID_PARAM1..7) and the NaN defaults
(``normalise_item``)."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from usvcore.mission import (
    COMMAND_SPECS,
    FIELD_RESULT,
    FIELDS,
    ROVER_HANDLING,
    MissionItem,
    NanMeaning,
    check_item,
    command_spec,
    normalise_item,
    validate_item,
)

M = mavlink
HOME = (45.7745, 126.678)


def test_every_command_the_simulator_flies_has_a_description():
    flown = {c for c, h in ROVER_HANDLING.items() if h.name in ("WAYPOINT", "LOITER", "RTL", "DO", "CONDITION")}
    assert flown <= set(COMMAND_SPECS)
    for spec in COMMAND_SPECS.values():
        for name, param in spec.params.items():
            assert name in FIELDS and param.meaning
            if param.nan is NanMeaning.DEFAULT and math.isfinite(param.minimum):
                assert param.minimum <= param.default <= param.maximum, (spec.summary, name)


@pytest.mark.parametrize(
    ("item", "result", "field", "words"),
    [
        (MissionItem(3, M.MAV_CMD_DO_JUMP, M.MAV_FRAME_MISSION, param1=1, param2=math.nan),
         M.MAV_MISSION_INVALID_PARAM2, "param2", "item 3 DO_JUMP: param2 (repeat count (-1: for ever)) is NaN"),
        (MissionItem(3, M.MAV_CMD_DO_JUMP, M.MAV_FRAME_MISSION, param1=1.5), M.MAV_MISSION_INVALID_PARAM1, "param1",
         "1.5 is not a whole number"),
        (MissionItem(2, M.MAV_CMD_NAV_WAYPOINT, M.MAV_FRAME_LOCAL_NED, x=math.nan, y=math.nan),
         M.MAV_MISSION_INVALID_PARAM5_X, "x", "x (position in the item's local frame) is NaN"),
        (MissionItem(2, M.MAV_CMD_NAV_WAYPOINT, M.MAV_FRAME_LOCAL_NED, x=1.0, y=2e6), M.MAV_MISSION_INVALID_PARAM6_Y,
         "y", "outside -100000 .. 100000 m"),
        (MissionItem(2, M.MAV_CMD_NAV_WAYPOINT, x=214.7483647, y=0.0), M.MAV_MISSION_INVALID_PARAM5_X, "x",
         "x (latitude) 214.748 is outside -90 .. 90 deg"),
        (MissionItem(2, M.MAV_CMD_NAV_WAYPOINT, x=HOME[0], y=HOME[1], param1=-5), M.MAV_MISSION_INVALID_PARAM1,
         "param1", "hold time at the point"),
        (MissionItem(2, M.MAV_CMD_NAV_LOITER_TIME, x=HOME[0], y=HOME[1], param1=math.nan),
         M.MAV_MISSION_INVALID_PARAM1, "param1", "loiter time"),
        (MissionItem(2, M.MAV_CMD_DO_CHANGE_SPEED, M.MAV_FRAME_MISSION, param2=1e30), M.MAV_MISSION_INVALID_PARAM2,
         "param2", "speed"),
        (MissionItem(2, M.MAV_CMD_CONDITION_DELAY, M.MAV_FRAME_MISSION, param1=-1), M.MAV_MISSION_INVALID_PARAM1,
         "param1", "delay"),
        (MissionItem(2, M.MAV_CMD_NAV_WAYPOINT, x=HOME[0], y=HOME[1], z=math.inf), M.MAV_MISSION_INVALID_PARAM7, "z",
         "not a finite number"),
        (MissionItem(2, M.MAV_CMD_NAV_WAYPOINT, frame=255), M.MAV_MISSION_UNSUPPORTED_FRAME, "frame", "MAV_FRAME 255"),
        (MissionItem(2, 65535, M.MAV_FRAME_MISSION), M.MAV_MISSION_UNSUPPORTED, "command", "unknown command id 65535"),
    ],
)  # fmt: skip
def test_a_refusal_names_the_result_the_field_and_its_meaning(item, result, field, words):
    check = check_item(item)
    assert (check.result, check.field) == (result, field)
    assert words in check.reason and check.result_name.startswith("MAV_MISSION_")
    assert validate_item(item) == result
    with pytest.raises(ValueError, match="item"):
        normalise_item(item)


def test_nan_that_means_default_is_accepted_and_replaced_by_the_default():
    speed = MissionItem(1, M.MAV_CMD_DO_CHANGE_SPEED, M.MAV_FRAME_MISSION, param1=math.nan, param2=math.nan,
                        param3=math.nan, param4=math.nan)  # fmt: skip
    assert check_item(speed).ok
    flown = normalise_item(speed)
    assert (flown.param1, flown.param2, flown.param3, flown.param4) == (0.0, -1.0, -1.0, 0.0)  # -1: no change
    wp = MissionItem(1, M.MAV_CMD_NAV_WAYPOINT, x=HOME[0], y=HOME[1], param1=math.nan, z=math.nan)
    assert check_item(wp).ok and normalise_item(wp).param1 == 0.0 and normalise_item(wp).z == 0.0


def test_a_command_without_a_description_gets_the_generic_one():
    takeoff = command_spec(M.MAV_CMD_NAV_TAKEOFF)
    assert takeoff.position and not takeoff.params
    servo_repeat = command_spec(M.MAV_CMD_DO_REPEAT_SERVO)
    assert not servo_repeat.position


special = st.sampled_from([math.nan, math.inf, -math.inf, 0.0, 1e30, -1e30, -1.0, 1.0, 45.0, 126.0, 0.5])


@settings(max_examples=300, deadline=None)
@given(st.sampled_from(sorted(COMMAND_SPECS)), st.sampled_from(sorted({0, 1, 2, 3, 5, 6, 7, 8, 10, 11, 77})),
       st.tuples(*[special] * 7))  # fmt: skip
def test_check_and_normalise_agree_and_an_accepted_item_has_only_usable_values(command, frame, values):
    item = MissionItem(1, command, frame, **dict(zip(FIELDS, values, strict=True)))
    check = check_item(item)
    if not check.ok:
        assert check.field is not None and check.reason.startswith("item 1 ")
        if check.field in FIELD_RESULT:
            assert check.result == FIELD_RESULT[check.field]
        return
    flown = normalise_item(item)
    spec = command_spec(command)
    for name in FIELDS:
        value = getattr(flown, name)
        param = spec.spec(name, frame)
        assert not math.isinf(value)
        if name in spec.params or (spec.position and name in ("x", "y") and frame in (0, 3, 5, 6, 10, 11, 1, 7, 8)):
            assert not math.isnan(value), (name, item)  # a parameter the command uses is never left NaN
            assert param.minimum <= value <= param.maximum
