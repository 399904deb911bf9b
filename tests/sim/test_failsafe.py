"""GCS failsafe over real UDP on 127.0.0.1: with FS_GCS_ENABLE=1, losing the ground station's HEARTBEAT during an
AUTO mission makes the simulator take FS_ACTION (HOLD or RTL) once FS_TIMEOUT has passed, seen in its HEARTBEAT
custom_mode and announced by STATUSTEXT; when the GCS comes back the failsafe clears and the mode stays. With
FS_GCS_ENABLE=2 the loss is announced and the AUTO mission goes on.

FS_TIMEOUT is a wall-clock timer (it watches a peer that lives in wall time, sim/clock.py), so the test measures it
in wall time even though the boat runs at a speed-up. The mode must change not before FS_TIMEOUT after our
last HEARTBEAT and not much after it (the late bound allows a loaded 2-core CI box).
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim.modes import Mode
from tests.harness import free_udp_port, start_sim
from tests.sim.peer import Peer, PeerTimeout
from usvcore.geo import LocalFrame
from usvcore.mission import MissionItem

HOME = (45.7745, 126.678)
FS_TIMEOUT_S = 2.0
LATE_SLACK_S = 2.5
EARLY_SLACK_S = 0.25  # scheduling jitter between our last send and the simulator's receive


def set_param(peer: Peer, name: str, value: float) -> None:
    reply = peer.request(
        mavlink.MAVLink_param_set_message(1, 1, name.encode(), value, mavlink.MAV_PARAM_TYPE_REAL32),
        "PARAM_VALUE",
        lambda m: m.param_id == name,
    )
    assert reply.param_value == pytest.approx(value), f"{name} not set"


def command(peer: Peer, cmd: int, *params: float) -> None:
    p = [*params, 0, 0, 0, 0, 0, 0, 0][:7]
    ack = peer.request(
        mavlink.MAVLink_command_long_message(1, 1, cmd, 0, *p), "COMMAND_ACK", lambda m: m.command == cmd
    )
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED, f"command {cmd}: result {ack.result}"


def long_mission() -> list[MissionItem]:
    """Home and two waypoints a kilometre out: the boat is still on its way when the link goes."""
    frame = LocalFrame(*HOME)
    far = [frame.to_wgs84(1000.0, 0.0), frame.to_wgs84(1000.0, 1000.0)]
    home = MissionItem(
        seq=0, command=mavlink.MAV_CMD_NAV_WAYPOINT, frame=mavlink.MAV_FRAME_GLOBAL, x=HOME[0], y=HOME[1]
    )
    return [home] + [
        MissionItem(seq=i + 1, command=mavlink.MAV_CMD_NAV_WAYPOINT, x=lat, y=lon) for i, (lat, lon) in enumerate(far)
    ]


@contextlib.contextmanager
def auto_mission(fs_enable: int, fs_action: int, check_no_false_alarm: bool = False) -> Iterator[Peer]:
    """A simulator flying a long AUTO mission for a heartbeating GCS (yielded) with these failsafe parameters;
    with ``check_no_false_alarm``, first show that AUTO lasts longer than FS_TIMEOUT while the GCS heartbeats."""
    port = free_udp_port()
    with start_sim(links=[f"udpin:127.0.0.1:{port}"], home=HOME, speedup=5.0) as sim, Peer(port) as gcs:
        gcs.heartbeats(True)
        gcs.wait("HEARTBEAT", timeout_s=10)
        set_param(gcs, "FS_GCS_ENABLE", fs_enable)
        set_param(gcs, "FS_TIMEOUT", FS_TIMEOUT_S)
        set_param(gcs, "FS_ACTION", fs_action)
        assert gcs.upload_mission(long_mission()).type == mavlink.MAV_MISSION_ACCEPTED
        command(gcs, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        command(gcs, mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, Mode.AUTO)
        since = gcs.mark()
        gcs.wait("HEARTBEAT", lambda m: m.custom_mode == Mode.AUTO, timeout_s=5, since=since)
        if check_no_false_alarm:
            with pytest.raises(PeerTimeout):
                gcs.wait("HEARTBEAT", lambda m: m.custom_mode != Mode.AUTO, timeout_s=FS_TIMEOUT_S + 1.0, since=since)
        yield gcs
        assert sim.poll() is None, "the simulator exited"


@pytest.mark.timeout(60)
@pytest.mark.parametrize(("fs_action", "expected"), [(2, Mode.HOLD), (1, Mode.RTL)], ids=["hold", "rtl"])
def test_gcs_heartbeat_loss_in_auto_triggers_fs_action_within_fs_timeout(fs_action, expected):
    with auto_mission(fs_enable=1, fs_action=fs_action, check_no_false_alarm=expected is Mode.HOLD) as gcs:
        gcs.heartbeats(False)
        since = gcs.mark()
        assert gcs.last_heartbeat_s is not None
        changed = gcs.wait("HEARTBEAT", lambda m: m.custom_mode != Mode.AUTO, timeout_s=FS_TIMEOUT_S + 5.0, since=since)
        assert Mode(changed.msg.custom_mode) is expected
        quiet_s = changed.at_s - gcs.last_heartbeat_s
        assert FS_TIMEOUT_S - EARLY_SLACK_S <= quiet_s <= FS_TIMEOUT_S + LATE_SLACK_S, f"failsafe after {quiet_s:.2f} s"
        text = gcs.wait("STATUSTEXT", lambda m: "failsafe" in m.text.lower(), timeout_s=3, since=since)
        assert text.msg.severity <= mavlink.MAV_SEVERITY_WARNING
        assert changed.msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED  # the failsafe changes mode, not arming

        # the GCS comes back: the failsafe clears, and (as ArduPilot) the vehicle stays in the failsafe mode
        since = gcs.mark()
        gcs.heartbeats(True)
        gcs.wait("STATUSTEXT", lambda m: "failsafe cleared" in m.text.lower(), timeout_s=5, since=since)
        with pytest.raises(PeerTimeout):
            gcs.wait("HEARTBEAT", lambda m: m.custom_mode != expected, timeout_s=1.5, since=since)


@pytest.mark.timeout(60)
def test_fs_gcs_enable_2_continues_the_auto_mission():
    """FS_GCS_ENABLE=2 is Rover's "failsafe, but carry on in AUTO": the loss is reported, the mode stays."""
    with auto_mission(fs_enable=2, fs_action=2) as gcs:
        gcs.heartbeats(False)
        since = gcs.mark()
        text = gcs.wait("STATUSTEXT", lambda m: "failsafe" in m.text.lower(), timeout_s=FS_TIMEOUT_S + 5.0, since=since)
        assert text.at_s - gcs.last_heartbeat_s >= FS_TIMEOUT_S - EARLY_SLACK_S
        with pytest.raises(PeerTimeout):
            gcs.wait("HEARTBEAT", lambda m: m.custom_mode != Mode.AUTO, timeout_s=1.5, since=since)
