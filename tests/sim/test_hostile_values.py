"""Nothing a peer sends stops the simulator: property-based fuzz (hypothesis) over real UDP, and the four crashes of
issue 8 as named regression tests.

- Mission items of every command the simulator knows, each field NaN, +/-inf, 0, huge, negative or ordinary, in
  every frame (and an unknown one), as MISSION_ITEM_INT and MISSION_ITEM, many per upload, then flown in AUTO.
- Parameters at both ends of their range, just outside it, and 0, then flown in AUTO and GUIDED with a current and
  a wind.

After each: the simulator process is alive, heartbeating and answering; it reported no failed step (``STEP
ERROR`` on stderr: ``start_sim`` also fails the module on one); a refused upload left the old mission; what it
stores holds no value it refuses (every stored item passes ``usvcore.mission.check_item``, every parameter its
range). One simulator process serves the module, with few examples, so the module stays fast.
"""

from __future__ import annotations

import math

import pytest
from hypothesis import HealthCheck, event, example, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim.params import PARAM_TABLE
from sim.process import STEP_ERROR_PREFIX
from tests.harness import free_udp_port, start_sim
from tests.sim.peer import Peer
from usvcore.mission import (
    COMMAND_SPECS,
    GLOBAL_FRAMES,
    KNOWN_FRAMES,
    LOCAL_FRAMES,
    ROVER_HANDLING,
    MissionItem,
    check_item,
)  # fmt: skip

HOME = (45.7745, 126.678)
pytestmark = pytest.mark.timeout(600)
M = mavlink
MODE = {"HOLD": 4, "AUTO": 10, "GUIDED": 15}
INT32_MAX, INT32_MIN = 2**31 - 1, -(2**31)
FUZZ = settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture],
                derandomize=True)  # fmt: skip


@pytest.fixture(scope="module")
def sim():
    port = free_udp_port()
    env = ["--set", "environment.current_speed_m_s=0.4", "--set", "environment.wind_speed_m_s=6"]
    with start_sim([f"udpin:127.0.0.1:{port}"], home=HOME, speedup=20.0, extra_args=env) as process:
        with Peer(port) as peer:
            peer.heartbeats(True)
            peer.wait("HEARTBEAT", timeout_s=30)
            yield process, peer
        assert process.poll() is None, "the simulator exited"


def assert_alive_and_sound(sim) -> None:
    """Heartbeating, answering the very next request, and no failed step reported."""
    process, peer = sim
    assert process.poll() is None, process.stderr
    since = peer.mark()
    peer.wait("HEARTBEAT", timeout_s=15, since=since)
    read = M.MAVLink_param_request_read_message(1, 1, b"FS_TIMEOUT", -1)
    peer.request(read, "PARAM_VALUE", lambda m: m.param_id == "FS_TIMEOUT", timeout_s=10, retries=2)
    assert STEP_ERROR_PREFIX not in process.stderr, process.stderr


def command(peer: Peer, cmd: int, *params: float) -> int:
    p = (list(params) + [0.0] * 7)[:7]
    msg = M.MAVLink_command_long_message(1, 1, cmd, 0, *p)
    return peer.request(msg, "COMMAND_ACK", lambda m: m.command == cmd, timeout_s=10, retries=2).result


def set_mode(peer: Peer, name: str) -> int:
    return command(peer, M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MODE[name])


def arm(peer: Peer, on: bool) -> int:
    return command(peer, M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0 if on else 0.0, 21196)


def fly(peer: Peer, mode: str, sim_s: float = 20.0) -> None:
    """``mode``, armed (forced), for ``sim_s`` of simulated time (GLOBAL_POSITION_INT's clock: a condition, so a
    loaded machine only makes it slower), then disarmed in HOLD."""
    set_mode(peer, mode)
    arm(peer, True)
    since = peer.mark()
    start = peer.wait("GLOBAL_POSITION_INT", timeout_s=15, since=since).msg.time_boot_ms
    peer.wait("GLOBAL_POSITION_INT", lambda m: m.time_boot_ms >= start + sim_s * 1000, timeout_s=60, since=since)
    arm(peer, False)
    set_mode(peer, "HOLD")


# --- raw uploads: the wire forms, whatever the values ------------------------------------------------------------
def wire_item(seq: int, cmd: int, frame: int, params: tuple[float, ...], form: str) -> mavlink.MAVLink_message:
    """One item on the wire; x / y in degrees (global frames) or metres (local), scaled for MISSION_ITEM_INT and
    clamped to its int32 fields there (so 1e30 degrees arrives as 214.7483647)."""
    p1, p2, p3, p4, x, y, z = params
    if form == "int":
        scale = 1e7 if frame in GLOBAL_FRAMES else 1e4 if frame in LOCAL_FRAMES else 1.0

        def as_int(v: float) -> int:
            return int(max(INT32_MIN, min(INT32_MAX, round(v * scale)))) if math.isfinite(v) else INT32_MAX

        return M.MAVLink_mission_item_int_message(1, 1, seq, frame, cmd, 0, 1, p1, p2, p3, p4, as_int(x), as_int(y),
                                                  z, 0)  # fmt: skip
    return M.MAVLink_mission_item_message(1, 1, seq, frame, cmd, 0, 1, p1, p2, p3, p4, x, y, z, 0)


def upload_raw(peer: Peer, messages: list[mavlink.MAVLink_message]) -> mavlink.MAVLink_message:
    """MISSION_COUNT, then each requested item as given; the final MISSION_ACK."""
    since = peer.mark()
    peer.send(M.MAVLink_mission_count_message(1, 1, len(messages), 0))
    for _ in range(4 * len(messages) + 4):
        rec = peer.wait(("MISSION_ACK", "MISSION_REQUEST_INT", "MISSION_REQUEST"), timeout_s=10, since=since)
        since = rec.index + 1
        if rec.msg.get_type() == "MISSION_ACK":
            return rec.msg
        peer.send(messages[rec.msg.seq])
    raise AssertionError("the upload did not end")


def home_item() -> mavlink.MAVLink_message:
    return MissionItem(0, M.MAV_CMD_NAV_WAYPOINT, M.MAV_FRAME_GLOBAL, x=HOME[0], y=HOME[1]).to_int_message(1, 1)


def nearby(seq: int, dn: float, de: float) -> MissionItem:
    return MissionItem(seq, M.MAV_CMD_NAV_WAYPOINT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                       x=HOME[0] + dn * 1e-5, y=HOME[1] + de * 1e-5)  # fmt: skip


GOOD = [MissionItem(0, M.MAV_CMD_NAV_WAYPOINT, M.MAV_FRAME_GLOBAL, x=HOME[0], y=HOME[1]), nearby(1, 3, 0),
        nearby(2, 3, 3), nearby(3, 0, 3)]  # fmt: skip


HOSTILE = [math.nan, math.inf, -math.inf, 0.0, 1e30, -1e30, -1.0, -1e6, 65536.0, 2.5]
COMMANDS = sorted(set(ROVER_HANDLING) | set(COMMAND_SPECS))
FRAMES = [M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_FRAME_GLOBAL_TERRAIN_ALT, M.MAV_FRAME_MISSION,
          M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_LOCAL_ENU, M.MAV_FRAME_LOCAL_OFFSET_NED, M.MAV_FRAME_BODY_NED]  # fmt: skip
ordinary = st.sampled_from([0.0, 1.0, 2.0, math.nan])
hostile = st.sampled_from(HOSTILE) | st.floats(allow_nan=True, allow_infinity=True, width=32)


@st.composite
def fuzzed_item(draw) -> tuple:
    """A plausible item (ordinary params, a position near home) with, most of the time, one field made hostile;
    the frame may be any known one, or one MAVLink does not define."""
    frame = draw(st.sampled_from(FRAMES) | st.sampled_from(sorted(KNOWN_FRAMES | {77, 255})))
    if frame in GLOBAL_FRAMES:
        x, y = HOME[0] + draw(st.floats(-3e-4, 3e-4)), HOME[1] + draw(st.floats(-3e-4, 3e-4))
    else:
        x, y = draw(st.floats(-30, 30)), draw(st.floats(-30, 30))
    fields = [draw(ordinary) for _ in range(4)] + [x, y, draw(ordinary)]
    if draw(st.booleans()) or draw(st.booleans()):  # 3 in 4 items carry one hostile field
        fields[draw(st.integers(0, 6))] = draw(hostile)
    return draw(st.sampled_from(COMMANDS)), frame, draw(st.sampled_from(["int", "float"])), tuple(fields)


@FUZZ
@given(st.lists(fuzzed_item(), min_size=1, max_size=12))
def test_fuzzed_missions_are_refused_naming_the_field_or_flown_in_auto(sim, items):
    _process, peer = sim
    assert peer.upload_mission(GOOD).type == M.MAV_MISSION_ACCEPTED
    before = peer.download_mission(timeout_s=10, retries=2)
    messages = [home_item()]
    for seq, (cmd, frame, form, fields) in enumerate(items, start=1):
        messages.append(wire_item(seq, cmd, frame, fields, form))
    ack = upload_raw(peer, messages)
    event(f"MISSION_ACK {mavlink.enums['MAV_MISSION_RESULT'][ack.type].name}")
    stored = peer.download_mission(timeout_s=10, retries=2)
    if ack.type == M.MAV_MISSION_ACCEPTED:
        assert len(stored) == len(messages)
        for stored_item in stored[1:]:
            assert check_item(stored_item).ok, stored_item  # it holds no value it refuses
        fly(peer, "AUTO")
    else:
        # refused: the old mission stays, and the result names what was wrong
        assert stored == before
        assert ack.type in {M.MAV_MISSION_UNSUPPORTED_FRAME, M.MAV_MISSION_UNSUPPORTED, M.MAV_MISSION_ERROR,
                            *range(M.MAV_MISSION_INVALID_PARAM1, M.MAV_MISSION_INVALID_PARAM7 + 1)}, ack  # fmt: skip
    assert_alive_and_sound(sim)


# --- parameters ---------------------------------------------------------------------------------------------------
FLOWN = [p for p in PARAM_TABLE if not p.name.startswith(("SR", "SYSID_THISMAV"))]  # rates / ids: not flight tuning


def param_value(peer: Peer, name: str, value: float | None = None) -> float:
    """PARAM_SET (or read when ``value`` is None); the value the vehicle then reports."""
    if value is None:
        msg = M.MAVLink_param_request_read_message(1, 1, name.encode(), -1)
    else:
        msg = M.MAVLink_param_set_message(1, 1, name.encode(), value, M.MAV_PARAM_TYPE_REAL32)
    return peer.request(msg, "PARAM_VALUE", lambda m: m.param_id == name, timeout_s=10, retries=2).param_value


def candidate(definition, where: str) -> float:
    span = max(1.0, definition.maximum - definition.minimum)
    return {"min": definition.minimum, "max": definition.maximum, "zero": 0.0,
            "below": definition.minimum - 0.01 * span, "above": definition.maximum + 0.01 * span}[where]  # fmt: skip


WHERE = st.sampled_from(["min", "max", "zero", "below", "above"])


@FUZZ
@given(st.lists(WHERE, min_size=len(FLOWN), max_size=len(FLOWN)))
@example(["min"] * len(FLOWN))
@example(["max"] * len(FLOWN))
@example(["zero"] * len(FLOWN))
def test_parameters_at_and_past_their_ends_are_flown_or_refused(sim, wheres):
    _process, peer = sim
    try:
        for definition, where in zip(FLOWN, wheres, strict=True):
            asked = candidate(definition, where)
            before = param_value(peer, definition.name)
            held = param_value(peer, definition.name, asked)
            inside = definition.minimum <= asked <= definition.maximum
            if inside:
                assert held == pytest.approx(asked, rel=1e-6, abs=1e-6), definition.name
            else:
                assert held == before, definition.name  # refused: the old value stays
            assert definition.minimum <= held <= definition.maximum  # it holds no value it refuses
        assert peer.upload_mission(GOOD).type == M.MAV_MISSION_ACCEPTED
        fly(peer, "AUTO")
        set_mode(peer, "GUIDED")
        arm(peer, True)
        for frame in (M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT):
            target = M.MAVLink_set_position_target_global_int_message(
                0, 1, 1, frame, 0b110111111000, int((HOME[0] + 5e-5) * 1e7), int(HOME[1] * 1e7), 0,
                0, 0, 0, 0, 0, 0, 0, 0,
            )  # fmt: skip
            peer.send(target)
        fly(peer, "GUIDED")
        assert_alive_and_sound(sim)
    finally:
        for definition in FLOWN:
            param_value(peer, definition.name, definition.default)


# --- the four crashes of issue 8 ----------------------------------------------------------------------------------
def test_regression_do_jump_with_a_nan_repeat_count_is_refused_naming_param2(sim):
    """It was accepted, and the simulator exited ("cannot convert float NaN to integer") when AUTO reached it."""
    _process, peer = sim
    jump = MissionItem(4, M.MAV_CMD_DO_JUMP, M.MAV_FRAME_MISSION, param1=1, param2=math.nan)
    since = peer.mark()
    ack = peer.upload_mission([*GOOD, jump])
    assert ack.type == M.MAV_MISSION_INVALID_PARAM2
    said = peer.wait("STATUSTEXT", lambda m: "Mission item 4" in m.text, timeout_s=10, since=since).msg.text
    assert said == "Mission item 4 DO_JUMP: bad param2"  # a ground station that shows STATUSTEXT learns which
    assert_alive_and_sound(sim)


def test_regression_local_ned_waypoint_with_nan_xy_as_mission_item_is_refused_naming_x(sim):
    """MISSION_ITEM (float form) in LOCAL_NED with x/y NaN was accepted; AUTO then died with a traceback and no
    STATUSTEXT, and downloading that mission failed."""
    _process, peer = sim
    assert peer.upload_mission(GOOD).type == M.MAV_MISSION_ACCEPTED
    bad = M.MAVLink_mission_item_message(1, 1, 4, M.MAV_FRAME_LOCAL_NED, M.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, 0,
                                         math.nan, math.nan, 0.0, 0)  # fmt: skip
    ack = upload_raw(peer, [*[i.to_float_message(1, 1) for i in GOOD], bad])
    assert ack.type == M.MAV_MISSION_INVALID_PARAM5_X
    assert len(peer.download_mission(timeout_s=10, retries=2)) == len(GOOD)  # the download works
    fly(peer, "AUTO")
    assert_alive_and_sound(sim)


@pytest.mark.parametrize("name", ["LOIT_RADIUS", "CRUISE_SPEED"])
def test_regression_a_zero_loiter_radius_or_cruise_speed_is_refused_with_the_range(sim, name):
    """PARAM_SET LOIT_RADIUS = 0 / CRUISE_SPEED = 0 were inside the ranges; armed in GUIDED with current, or in
    AUTO, the simulator exited (ZeroDivisionError; "cruise_speed_m_s = 0.0 must be > 0")."""
    _process, peer = sim
    before = param_value(peer, name)
    since = peer.mark()
    assert param_value(peer, name, 0.0) == before
    text = peer.wait("STATUSTEXT", lambda m: name in m.text, timeout_s=10, since=since).msg.text
    assert "refused" in text and "outside" in text, text
    assert peer.upload_mission(GOOD).type == M.MAV_MISSION_ACCEPTED
    fly(peer, "GUIDED")
    fly(peer, "AUTO")
    assert_alive_and_sound(sim)
