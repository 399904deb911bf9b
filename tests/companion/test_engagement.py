"""The companion's engagement state machine and sample merging, driven directly (no processes, no threads, no
clock): typed events in with a time and what the receive thread saw, the actions out checked one by one."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

from autopilot.companion.backends import Backend
from autopilot.companion.config import TimeoutConfig
from autopilot.companion.engage import FcView
from autopilot.companion.engagement import (
    TELEMETRY_GAP_S,
    WARNING_PERIOD_S,
    Ack,
    CheckMission,
    CommandArrived,
    Continue,
    DownloadForEngage,
    Engagement,
    EngageMissionDownloaded,
    EngageState,
    EnsureGcsParams,
    Exit,
    FcLinkChanged,
    FcRebooted,
    Follow,
    Hold,
    HoldHere,
    HoldRefused,
    InternalError,
    MissionChecked,
    MissionCurrentChanged,
    ModeProblem,
    Observed,
    PrepareFc,
    Release,
    RequestStreams,
    Say,
    SetCurrent,
    Shutdown,
    Stepped,
    StreamsRequested,
    Tell,
    Tick,
    Warn,
    mode_problem,
    same_mission,
)
from autopilot.companion.samples import MAX_FIELD_SKEW_S, SampleMerger
from gcs.connection import LinkState
from usvcore.geo import LocalFrame
from usvcore.mission import MissionItem

TIMEOUTS = TimeoutConfig()  # telemetry 0.5 s, FC heartbeat 3 s, shore 3 s, mission re-check 5 s
FRAME = LocalFrame(45.0, 10.0)
START = CommandArrived(M.MAV_CMD_MISSION_START)
WARNING = M.MAV_SEVERITY_WARNING


def wp(seq: int, north: float, east: float) -> MissionItem:
    lat, lon = FRAME.to_wgs84(north, east)
    return MissionItem(seq, M.MAV_CMD_NAV_WAYPOINT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, x=lat, y=lon)


MISSION = (MissionItem(0, M.MAV_CMD_NAV_WAYPOINT, M.MAV_FRAME_GLOBAL, x=45.0, y=10.0),
           wp(1, 50, 0), wp(2, 50, 50), wp(3, 0, 50), wp(4, 0, 0))  # fmt: skip


def view(*, fresh: bool = True, armed: bool = True, mode: str = "GUIDED", position_age_s: float | None = 0.1,
         shore_age_s: float | None = 0.5) -> FcView:  # fmt: skip
    return FcView(heartbeat_fresh=fresh, armed=armed, mode=mode, position_age_s=position_age_s, mission_items=None,
                  shore_heartbeat_age_s=shore_age_s)  # fmt: skip


def seen(*, current: tuple[int, int] | None = (1, 5), telemetry_age_s: float | None = 0.1,
         heartbeat_age_s: float | None = 0.5, **fc) -> Observed:  # fmt: skip
    return Observed(view(**fc), current, telemetry_age_s, heartbeat_age_s)


def machine(backend: Backend = Backend.YAW_RATE) -> Engagement:
    return Engagement(backend, TIMEOUTS, fc_system_id=1, controller_name="mpc")


def texts(actions) -> list[str]:
    return [a.text for a in actions if isinstance(a, Tell)]


def engaged(backend: Backend = Backend.YAW_RATE, now: float = 10.0) -> Engagement:
    e = machine(backend)
    mode = backend.fc_mode
    assert e.handle(START, now, seen(mode=mode)) == [Ack(M.MAV_RESULT_IN_PROGRESS), DownloadForEngage()]
    actions = e.handle(EngageMissionDownloaded(MISSION), now, seen(mode=mode))
    assert actions[-1] == Ack(M.MAV_RESULT_ACCEPTED) and e.engaged
    return e


# ============================================================ engaging
def test_an_engagement_says_in_progress_downloads_the_mission_then_follows_it_says_so_and_acks_last():
    e = machine()
    assert e.handle(START, 10.0, seen()) == [Ack(M.MAV_RESULT_IN_PROGRESS), DownloadForEngage()]
    assert e.state is EngageState.STANDBY, "not engaged before the mission is read"
    actions = e.handle(EngageMissionDownloaded(MISSION), 10.5, seen())
    assert e.engaged and e.plan is not None
    plan = e.plan
    assert actions == [
        Follow(plan, new=True),
        Say(f"engaged: {len(plan.path)} waypoints from item 1"),
        Tell(f"engaged (yaw-rate, mpc): items 1..4, {len(plan.path)} waypoints"),
        Ack(M.MAV_RESULT_ACCEPTED),
    ]
    assert e.handle(START, 11.0, seen()) == [Ack(M.MAV_RESULT_ACCEPTED)], "a repeated MISSION_START changes nothing"


def test_the_steering_back_end_reads_the_gcs_id_before_its_first_override():
    e = machine(Backend.STEERING)
    e.handle(CommandArrived(M.MAV_CMD_DO_PAUSE_CONTINUE, 1), 0.0, seen(mode="MANUAL"))
    actions = e.handle(EngageMissionDownloaded(MISSION), 0.0, seen(mode="MANUAL"))
    assert actions[0] == EnsureGcsParams() and isinstance(actions[1], Follow)


def test_the_current_item_is_where_the_path_starts():
    e = machine()
    e.handle(START, 0.0, seen())
    e.handle(EngageMissionDownloaded(MISSION), 0.0, seen(current=(3, 5)))
    assert e.plan is not None and e.plan.start_seq == 3


@pytest.mark.parametrize(("fc", "result", "reason"), [
    ({"fresh": False}, M.MAV_RESULT_TEMPORARILY_REJECTED, "no heartbeat from the flight controller"),
    ({"armed": False}, M.MAV_RESULT_DENIED, "vehicle not armed"),
    ({"mode": "HOLD"}, M.MAV_RESULT_DENIED, "mode HOLD, needs GUIDED"),
    ({"position_age_s": None}, M.MAV_RESULT_TEMPORARILY_REJECTED, "no fresh position"),
])  # fmt: skip
def test_a_refusal_acks_with_its_result_then_tells_and_says_why(fc, result, reason):
    e = machine()
    text = f"companion: not engaged: {reason}"
    assert e.handle(START, 0.0, seen(**fc)) == [Ack(result), Tell(text, WARNING), Say(text)]
    assert not e.engaged


def test_a_refusal_after_the_download_and_a_failed_download():
    e = machine()
    e.handle(START, 0.0, seen())
    actions = e.handle(EngageMissionDownloaded(None, "timed out"), 1.0, seen())
    assert actions[0] == Ack(M.MAV_RESULT_TEMPORARILY_REJECTED)
    assert texts(actions) == ["companion: not engaged: mission download failed: timed out"]
    e.handle(START, 2.0, seen())
    actions = e.handle(EngageMissionDownloaded(MISSION[:1]), 2.0, seen())
    assert actions[0] == Ack(M.MAV_RESULT_DENIED) and texts(actions) == ["companion: not engaged: no mission"]
    assert e.handle(EngageMissionDownloaded(MISSION), 3.0, seen()) == [], "a download nobody waits for is dropped"
    assert not e.engaged


def test_only_the_whole_mission_and_known_commands_are_accepted():
    e = machine()
    actions = e.handle(CommandArrived(M.MAV_CMD_MISSION_START, 2, 3), 0.0, seen())
    assert actions[0] == Ack(M.MAV_RESULT_DENIED) and "first/last item 2/3" in texts(actions)[0]
    assert e.handle(CommandArrived(M.MAV_CMD_NAV_LAND), 0.0, seen()) == [Ack(M.MAV_RESULT_UNSUPPORTED)]
    assert e.handle(CommandArrived(M.MAV_CMD_DO_PAUSE_CONTINUE, 0), 0.0, seen()) == [Ack(M.MAV_RESULT_ACCEPTED)]


def test_hold_here_is_a_loiter_unlim_command_taken_only_while_engaged():
    hold = M.MAV_CMD_NAV_LOITER_UNLIM
    e = machine()
    actions = e.handle(CommandArrived(hold), 0.0, seen())
    assert actions[0] == Ack(M.MAV_RESULT_DENIED) and "not engaged" in texts(actions)[0]
    e = engaged()
    assert e.handle(CommandArrived(hold, param4=math.nan), 11.0, seen()) == [HoldHere(None, None, None),
                                                                            Ack(M.MAV_RESULT_ACCEPTED)]  # fmt: skip
    here = e.handle(CommandArrived(hold, param4=90.0, lat_deg=45.0001, lon_deg=10.0), 11.0, seen())
    assert here[0] == HoldHere(45.0001, 10.0, pytest.approx(math.pi / 2))
    bad = e.handle(CommandArrived(hold, lat_deg=95.0, lon_deg=10.0), 11.0, seen())
    assert bad[0] == Ack(M.MAV_RESULT_DENIED) and "hold refused" in texts(bad)[0]
    # continue while engaged ends an operator's hold (the runtime knows whether there is one)
    resumed = e.handle(CommandArrived(M.MAV_CMD_DO_PAUSE_CONTINUE, 1), 11.0, seen())
    assert resumed == [Continue(), Ack(M.MAV_RESULT_ACCEPTED)]
    assert e.engaged


# ============================================================ disengaging
def test_a_stop_request_releases_the_output_and_says_why():
    e = engaged()
    actions = e.handle(CommandArrived(M.MAV_CMD_DO_PAUSE_CONTINUE, 0), 11.0, seen())
    text = "disengaged: stopped by request"
    assert actions == [Release(True), Tell(text, WARNING), Say(text), Ack(M.MAV_RESULT_ACCEPTED)]
    assert not e.engaged and e.plan is None


def test_a_mode_change_only_releases_the_output_it_has_halted_already():
    e = engaged()
    actions = e.handle(ModeProblem("mode changed to HOLD"), 11.0, seen())
    assert actions[0] == Release(stop_output=False) and texts(actions) == ["disengaged: mode changed to HOLD"]
    assert e.handle(ModeProblem("mode changed to HOLD"), 11.1, seen()) == [], "said once"


def test_stale_telemetry_disengages_and_each_good_step_keeps_it_fresh():
    e = engaged(now=10.0)
    assert e.handle(Tick(), 10.4, seen()) == []
    assert e.handle(Stepped(0), 10.4, seen()) == []
    assert e.handle(Tick(), 10.8, seen()) == [], "0.4 s since the last good step"
    actions = e.handle(Tick(), 11.0, seen())
    assert texts(actions) == ["disengaged: telemetry stale: no usable position and attitude for 0.6 s"]
    assert not e.engaged


def test_steering_disengages_when_the_shore_heartbeat_is_lost():
    e = engaged(Backend.STEERING)
    assert e.handle(Tick(), 10.1, seen(mode="MANUAL", shore_age_s=2.9)) == []
    actions = e.handle(Tick(), 10.2, seen(mode="MANUAL", shore_age_s=3.1))
    assert texts(actions) == ["disengaged: shore heartbeat lost: overrides released so that the flight controller's "
                              "GCS failsafe sees the dead shore link"]  # fmt: skip
    assert not engaged().handle(Tick(), 10.2, seen(shore_age_s=None)), "the yaw-rate back-end does not need the shore"


@pytest.mark.parametrize(("event", "said", "told"), [
    (FcLinkChanged(LinkState.LOST), "flight controller heartbeat lost", "disengaged: flight controller heartbeat lost"),
    (FcRebooted(1200), "flight controller 1 rebooted: asking for its streams again",
     "disengaged: flight controller rebooted"),
    (Shutdown(), "disengaged: companion shutting down", "disengaged: companion shutting down"),
    (InternalError("boom"), "internal error: boom", "disengaged: internal error (boom)"),
])  # fmt: skip
def test_what_disengages_from_outside(event, said, told):
    e = engaged()
    actions = e.handle(event, 11.0, seen())
    assert Say(said) == actions[0] or Say(said) in actions
    assert told in texts(actions) and Release(True) in actions and not e.engaged
    if isinstance(event, FcRebooted):
        assert actions[-1] == PrepareFc()
    if isinstance(event, Shutdown):
        assert actions[-1] == Exit()


def test_in_standby_the_same_events_only_say_what_happened():
    e = machine()
    assert e.handle(FcLinkChanged(LinkState.LOST), 0.0, seen()) == [Say("flight controller heartbeat lost")]
    assert e.handle(Shutdown(), 0.0, seen()) == [Exit()]
    assert e.handle(InternalError("boom"), 0.0, seen()) == [Say("internal error: boom")]
    assert e.handle(HoldRefused("DENIED"), 0.0, seen()) == [
        Tell("mission complete, but HOLD was refused: DENIED", WARNING)]


def test_the_link_coming_up_announces_standby_and_prepares_the_fc():
    e = machine()
    standby = "started: standby, not steering (yaw-rate back-end); engage it from the shore app"
    assert e.handle(FcLinkChanged(LinkState.CONNECTED), 0.0, seen()) == [
        Say("flight controller 1 connected"), Say(standby), Tell(standby, M.MAV_SEVERITY_NOTICE), PrepareFc()]
    actions = e.handle(FcLinkChanged(LinkState.REGAINED), 1.0, seen())
    assert actions[0] == Say("flight controller 1 regained")
    assert texts(actions) == ["flight controller link back: standby, not steering (yaw-rate back-end); engage it "
                              "from the shore app"]  # fmt: skip
    assert "engaged" not in standby, "the words crews and tests read as engagements"


# ============================================================ the mission while engaged
def test_waypoints_reached_move_the_current_item_and_the_end_holds():
    e = engaged()
    assert e.handle(Stepped(1, reached=True), 11.0, seen()) == [SetCurrent(2)]
    assert e.handle(MissionCurrentChanged(2, 5), 11.1, seen()) == [], "our own MISSION_SET_CURRENT"
    actions = e.handle(Stepped(3, finished=True), 12.0, seen())
    assert actions == [Release(True), Tell("disengaged: mission complete, HOLD", WARNING),
                       Say("disengaged: mission complete, HOLD"), Hold()]  # fmt: skip


def test_another_station_moving_the_current_item_re_plans_from_there():
    e = engaged()
    actions = e.handle(MissionCurrentChanged(3, 5), 11.0, seen(current=(3, 5)))
    assert actions[0] == Tell("current item set to 3 by another station: following from there")
    assert e.plan is not None and e.plan.start_seq == 3 and actions[1] == Follow(e.plan, new=False)
    assert e.handle(MissionCurrentChanged(3, 5), 11.1, seen()) == [], "where it already follows from"


def test_a_changed_item_count_re_checks_the_mission_once_at_a_time():
    e = engaged()
    assert e.handle(MissionCurrentChanged(1, 6), 11.0, seen()) == [CheckMission()]
    assert e.handle(MissionCurrentChanged(1, 7), 11.1, seen()) == [], "one re-check at a time"
    assert e.handle(MissionChecked(MISSION), 11.5, seen()) == [], "the same mission"
    changed = (*MISSION[:4], wp(4, 10, 10), wp(5, 0, 0))
    actions = e.handle(MissionChecked(changed), 12.0, seen(current=(2, 6)))
    assert actions[0] == Tell("mission changed: following it from item 2")
    assert e.plan is not None and Follow(e.plan, new=False) in actions
    assert e.handle(MissionChecked(MISSION[:1]), 12.5, seen())[0] == Release(True), "nothing left to follow"


def test_the_mission_is_re_read_every_mission_check_s():
    e = engaged(now=10.0)
    for t in (10.2, 10.4, 10.6):  # steps keep the telemetry fresh
        e.handle(Stepped(0), t, seen())
        assert e.handle(Tick(), t, seen()) == []
    now = 10.0
    while now < 20.0:
        now += 0.25
        e.handle(Stepped(0), now, seen())
        actions = e.handle(Tick(), now, seen())
        if actions:
            break
    assert actions == [CheckMission()] and now > 10.0 + TIMEOUTS.mission_check_s


def test_a_mission_re_check_that_failed_is_dropped():
    e = engaged()
    e.handle(MissionCurrentChanged(1, 6), 11.0, seen())
    assert e.handle(MissionChecked(None), 11.5, seen()) == []
    assert e.handle(MissionCurrentChanged(1, 7), 11.6, seen()) == [CheckMission()], "a new re-check may start"


# ============================================================ warnings
def test_the_same_warning_is_said_at_most_every_warning_period():
    e = machine()
    first = e.handle(Warn("telemetry", "ignored: bad"), 0.0, seen())
    assert first == [Say("ignored: bad"), Tell("ignored: bad", WARNING)]
    assert e.handle(Warn("telemetry", "ignored: bad"), WARNING_PERIOD_S - 0.1, seen()) == []
    assert e.handle(Warn("gnss", "ignored: other"), 0.1, seen()) != [], "another key"
    assert e.handle(Warn("telemetry", "ignored: bad"), WARNING_PERIOD_S + 0.1, seen()) == first
    assert texts(e.handle(StreamsRequested(("ATTITUDE: timed out",)), 5.0, seen())) == [
        "stream request failed: ATTITUDE: timed out"]


# ============================================================ a quick FC reboot: heartbeats but no streams
def up(now: float = 0.0) -> Engagement:
    """Standby, the link up and the streams asked for at ``now``."""
    e = machine()
    assert e.handle(FcLinkChanged(LinkState.CONNECTED), now, seen(telemetry_age_s=None))[-1] == PrepareFc()
    assert e.handle(StreamsRequested(), now, seen(telemetry_age_s=None)) == []
    return e


def test_heartbeat_without_telemetry_asks_for_the_streams_again_and_says_so_once():
    e = up(0.0)
    assert e.handle(Tick(), TELEMETRY_GAP_S - 0.1, seen(telemetry_age_s=None)) == []
    text = "flight controller 1 heartbeat but no telemetry for 3.1 s: asking for its streams again"
    assert e.handle(Tick(), 3.1, seen(telemetry_age_s=None)) == [Say(text), Tell(text, WARNING), RequestStreams()]
    assert text.startswith("flight controller 1 ")
    assert e.handle(Tick(), 3.5, seen(telemetry_age_s=None)) == [], "one request at a time"
    e.handle(StreamsRequested(), 4.0, seen(telemetry_age_s=None))
    assert e.handle(Tick(), 6.9, seen(telemetry_age_s=None)) == [], "rate-limited"
    assert e.handle(Tick(), 7.1, seen(telemetry_age_s=None)) == [RequestStreams()], "asked again, not said again"
    e.handle(StreamsRequested(), 7.2, seen(telemetry_age_s=None))
    assert e.handle(Tick(), 8.0, seen(telemetry_age_s=0.05)) == [], "the streams flow again: the episode ends"
    # a later gap of the streams (another reboot) is a new episode, measured from the last telemetry
    assert e.handle(Tick(), 11.0, seen(telemetry_age_s=2.9)) == []
    again = e.handle(Tick(), 11.2, seen(telemetry_age_s=3.1))
    assert again[-1] == RequestStreams() and texts(again) == [
        "flight controller 1 heartbeat but no telemetry for 3.1 s: asking for its streams again"]


def test_no_request_without_a_fresh_heartbeat_nor_while_one_is_under_way():
    e = up(0.0)
    assert e.handle(Tick(), 3.5, seen(telemetry_age_s=3.5, heartbeat_age_s=3.2)) == [], "the FC went silent altogether"
    assert e.handle(Tick(), 3.6, seen(telemetry_age_s=None, heartbeat_age_s=None)) == []
    assert e.handle(Tick(), 10.0, seen(fresh=False, telemetry_age_s=None)) == [], "the link's return asks for them"
    assert e.handle(Tick(), 10.5, seen(telemetry_age_s=None)) == [], "heartbeat fresh again: watched from here"
    assert e.handle(Tick(), 13.6, seen(telemetry_age_s=None))[-1] == RequestStreams()
    e2 = machine()
    e2.handle(FcLinkChanged(LinkState.CONNECTED), 0.0, seen(telemetry_age_s=None))
    assert e2.handle(Tick(), 20.0, seen(telemetry_age_s=None)) == [], "the first request has not finished"


def test_flowing_telemetry_is_never_asked_for_again():
    e = up(0.0)
    for t in range(1, 30):
        assert e.handle(Tick(), float(t), seen(telemetry_age_s=0.2)) == []


def test_a_gap_while_engaged_disengages_and_asks_for_the_streams():
    e = engaged(now=10.0)
    e.handle(StreamsRequested(), 10.0, seen())
    actions = e.handle(Tick(), 13.5, seen(telemetry_age_s=3.5))
    assert texts(actions)[0].startswith("flight controller 1 heartbeat but no telemetry for 3.5 s")
    assert "disengaged: telemetry stale: no usable position and attitude for 3.5 s" in texts(actions)
    assert RequestStreams() in actions and not e.engaged


# ============================================================ pure helpers
def test_mode_problem_and_same_mission():
    def hb(mode: int, armed: bool) -> M.MAVLink_heartbeat_message:
        flags = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (M.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
        return M.MAVLink_heartbeat_message(M.MAV_TYPE_SURFACE_BOAT, M.MAV_AUTOPILOT_ARDUPILOTMEGA, flags, mode, 0, 3)

    assert mode_problem(Backend.YAW_RATE, hb(15, True)) is None  # 15: GUIDED
    assert mode_problem(Backend.YAW_RATE, hb(4, True)) == "mode changed to HOLD"
    assert mode_problem(Backend.YAW_RATE, hb(15, False)) == "vehicle disarmed"
    from dataclasses import replace

    assert same_mission(MISSION, [replace(i, current=1 if i.seq == 2 else 0) for i in MISSION])
    assert not same_mission(MISSION, MISSION[:4]) and not same_mission(MISSION, (*MISSION[:4], wp(4, 1, 1)))


def test_samples_merge_within_the_skew_and_a_backstep_is_a_reboot():
    m = SampleMerger()
    pos, att = (45.0, 10.0, 1.0, 0.5), (0.3, 0.01)
    assert m.add(1000, 1.0, position=pos).sample is None
    got = m.add(1020, 1.1, attitude=att)
    assert got.sample is not None and got.sample.time_ms == 1020 and got.sample.heading_rad == 0.3
    assert got.sample.rx_perf_s == 1.1 and not got.rebooted
    assert not m.add(1010, 1.2, position=pos).used, "older than what was used: late"
    m.add(2000, 1.3, position=pos)
    skewed = 2000 + int(MAX_FIELD_SKEW_S * 1000) + 1
    assert m.add(skewed, 1.4, attitude=att).sample is None, "too far apart: wait for the other message"
    assert m.add(skewed + 5, 1.5, position=pos).sample is not None
    rebooted = m.add(300, 2.0, attitude=att)
    assert rebooted.rebooted and rebooted.used and rebooted.sample is None and m.last_ms == 300
    assert m.add(320, 2.1, position=pos).sample is not None, "merging goes on from the new stamps"
