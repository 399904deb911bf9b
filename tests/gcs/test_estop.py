"""Emergency stop against the simulator process over real UDP: forced disarm + HOLD acknowledged, also in the
middle of a 500-item mission upload (acknowledged before the upload finishes), and a bounded report when the
vehicle is gone."""

from __future__ import annotations

import threading
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.connection import Connection
from gcs.estop import EmergencyStop
from tests.gcs.sim_fixtures import sim_vehicle, square_mission
from tests.gcs.udp_peer import UdpPeer
from tests.harness import free_udp_port, wait_until


@pytest.fixture(scope="module")
def boat():
    with sim_vehicle() as (vehicle, _sim):
        yield vehicle


def _armed_in_manual(boat) -> None:
    boat.set_mode("MANUAL")
    boat.arm()
    assert boat.state.armed is True


def test_estop_disarms_and_holds(boat):
    _armed_in_manual(boat)
    report = boat.emergency_stop()
    assert report.ok and report.complete, report.summary()
    assert report.disarm.answer == "MAV_RESULT_ACCEPTED" and report.hold.answer == "MAV_RESULT_ACCEPTED"
    assert report.disarm_confirmed is True and "HEARTBEAT shows disarmed" in report.summary()
    assert wait_until(lambda: (boat.state.armed, boat.state.mode) == (False, "HOLD"), 3.0)
    assert "forced" in " ".join(m.text for m in boat.state.messages)  # the vehicle logged a forced disarm


def test_estop_during_a_500_item_upload_is_acknowledged_before_the_upload_ends(boat):
    _armed_in_manual(boat)
    items = square_mission(500)
    progress: list[tuple[float, int]] = []  # (when, items sent)
    finished: dict[str, object] = {}

    def upload() -> None:
        def on_progress(done: int, _total: int) -> None:
            progress.append((time.monotonic(), done))

        finished["report"] = boat.missions.upload(items, progress=on_progress)
        finished["at"] = time.monotonic()

    uploader = threading.Thread(target=upload)
    uploader.start()
    try:
        assert wait_until(lambda: progress and progress[-1][1] >= 20, 10.0), "upload did not start"
        stop_sent_at = time.monotonic()
        report = boat.emergency_stop()  # returns once a HEARTBEAT confirms, later than the ACKs
    finally:
        uploader.join(30.0)
    assert report.complete, report.summary()
    acked_at = stop_sent_at + max(report.disarm.latency_s, report.hold.latency_s)
    done_when_acked = next(done for at, done in reversed(progress) if at <= acked_at)
    assert done_when_acked < 500, "the stop should land mid-upload"
    assert "at" in finished, "upload did not finish"
    assert acked_at < finished["at"]  # acknowledged first, while items were still going out
    assert finished["report"].verified and finished["report"].items == 500  # the stop did not break the upload
    assert wait_until(lambda: (boat.state.armed, boat.state.mode) == (False, "HOLD"), 3.0)


def test_estop_without_a_vehicle_reports_what_was_not_acknowledged():
    with Connection(f"udpout:127.0.0.1:{free_udp_port()}") as conn:
        stop = EmergencyStop(conn, 1, retry_interval_s=0.05, timeout_s=0.3)
        started = time.monotonic()
        report = stop()
        assert time.monotonic() - started < 2.0  # bounded (generous: not a speed test)
    assert not report.ok and not report.complete
    assert report.disarm_confirmed is None  # nothing was acknowledged, so nothing to confirm
    assert report.disarm.attempts == 6 and report.hold.attempts == 6
    assert report.disarm.answer.startswith("no COMMAND_ACK after 6 attempts")
    assert "forced disarm: no COMMAND_ACK" in report.summary()


def _acks_everything(peer, msg) -> None:
    """A vehicle that says ACCEPTED to every command (the ACK a stop may mistake for its own)."""
    if msg.get_type() == "COMMAND_LONG":
        peer.send(mavlink.MAVLink_command_ack_message(msg.command, mavlink.MAV_RESULT_ACCEPTED, 0, 0, 255, 190))


def test_an_ack_the_heartbeat_contradicts_is_not_trusted_and_the_disarm_is_sent_again():
    port = free_udp_port()
    with Connection(f"udpin:127.0.0.1:{port}") as conn:
        peer = UdpPeer(port, system_id=1, on_message=_acks_everything)
        peer.base_mode |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED  # ...but stays armed
        try:
            conn.wait_vehicle(1, 2.0)
            report = EmergencyStop(conn, 1, confirm_timeout_s=1.0)()
            disarms = [m for m in peer.of_type("COMMAND_LONG") if m.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM]
        finally:
            peer.close()
    assert report.disarm.accepted and report.disarm_confirmed is False
    assert not report.ok and not report.complete
    assert "HEARTBEAT still shows it ARMED" in report.summary()
    assert len(disarms) >= 3 and all(m.param1 == 0 and m.param2 == 21196 for m in disarms)  # insisted, forced


def test_a_heartbeat_that_shows_disarmed_confirms_the_stop():
    def disarm_when_told(peer, msg) -> None:
        if msg.get_type() == "COMMAND_LONG" and msg.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            peer.base_mode &= ~mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        _acks_everything(peer, msg)

    port = free_udp_port()
    with Connection(f"udpin:127.0.0.1:{port}") as conn:
        peer = UdpPeer(port, system_id=1, on_message=disarm_when_told)
        peer.base_mode |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        try:
            conn.wait_vehicle(1, 2.0)
            report = EmergencyStop(conn, 1, confirm_timeout_s=1.0)()
        finally:
            peer.close()
    assert report.complete and report.disarm_confirmed is True, report.summary()


@pytest.mark.parametrize(
    ("kwargs", "text"),
    [
        ({"retry_interval_s": 0}, "retry_interval_s must be a positive number, got 0"),
        ({"retry_interval_s": 0.5, "timeout_s": 0.1}, r"timeout_s must be >= retry_interval_s \(0.5\), got 0.1"),
        ({"confirm_timeout_s": -1}, "confirm_timeout_s must be a number >= 0, got -1"),
    ],
)
def test_bad_estop_settings_are_named(kwargs, text):
    with (
        Connection(f"udpout:127.0.0.1:{free_udp_port()}", heartbeat=False) as conn,
        pytest.raises(ValueError, match=text),
    ):
        EmergencyStop(conn, 1, **kwargs)


def test_estop_through_a_radio_losing_half_the_packets_is_still_acknowledged():
    from tests.gcs.sim_fixtures import HOME
    from tests.harness import start_sim
    from tests.lossy_proxy import LinkImpairment, LossyProxy

    sim_port, proxy_port = free_udp_port(), free_udp_port()
    with start_sim([f"udpin:127.0.0.1:{sim_port}"], speedup=5.0, home=HOME), LossyProxy(
        proxy_port, sim_port, LinkImpairment(drop=0.5, duplicate=0.05, reorder=0.05), seed=11, lifetime_s=60
    ), Connection(f"udpout:127.0.0.1:{proxy_port}") as conn:  # fmt: skip
        conn.wait_vehicle(1, 10.0)
        reports = [EmergencyStop(conn, 1)() for _ in range(5)]
    assert all(r.complete for r in reports), [r.summary() for r in reports if not r.complete]
    # at 50 % loss each way, a round trip fails 3 times in 4: the retries did the work
    assert sum(r.disarm.attempts + r.hold.attempts for r in reports) > 2 * len(reports)


def test_the_confirmation_comes_from_the_heartbeat_asked_for_not_the_periodic_one():
    """A flight controller whose periodic HEARTBEAT is 30 s apart: only the one the stop asks for (REQUEST_MESSAGE,
    param1 0) can confirm the disarm within the 2.5 s the stop waits."""

    def vehicle(peer, msg) -> None:
        if msg.get_type() != "COMMAND_LONG":
            return
        if msg.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            peer.base_mode &= ~mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        if msg.command == mavlink.MAV_CMD_REQUEST_MESSAGE and msg.param1 == mavlink.MAVLINK_MSG_ID_HEARTBEAT:
            peer.heartbeat()  # the answer first, then the ACK, as ArduPilot and the simulator do
        _acks_everything(peer, msg)

    port = free_udp_port()
    with Connection(f"udpin:127.0.0.1:{port}") as conn:
        peer = UdpPeer(port, system_id=1, on_message=vehicle, beat_s=30.0)
        peer.base_mode |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        try:
            peer.heartbeat()  # one HEARTBEAT so the link knows the vehicle; the next periodic one is 30 s away
            conn.wait_vehicle(1, 5.0)
            report = EmergencyStop(conn, 1)()
            requests = [m for m in peer.of_type("COMMAND_LONG") if m.command == mavlink.MAV_CMD_REQUEST_MESSAGE]
        finally:
            peer.close()
    assert report.complete and report.disarm_confirmed is True, report.summary()
    assert requests and all(m.param1 == mavlink.MAVLINK_MSG_ID_HEARTBEAT for m in requests)
    assert report.heartbeat_requests == len(requests)
    assert report.confirm_latency_s is not None and report.confirm_latency_s < 2.5
    assert "ms after the ACK" in report.summary()
