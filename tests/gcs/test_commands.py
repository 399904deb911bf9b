"""CommandTransaction (the command protocol as a pure state machine) with a fake clock, one test per path."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.commands import CommandRequest, CommandTimeouts, CommandTransaction, TransactionState, command_label
from gcs.errors import CommandDenied, CommandError, CommandTimeout, CommandUnsupported

GCS_SYSID = 255
VEHICLE = 1
ARM = mavlink.MAV_CMD_COMPONENT_ARM_DISARM


def ack(result: int, command: int = ARM, *, src: int = VEHICLE, comp: int = 1, target: int = GCS_SYSID, progress=0):
    """A COMMAND_ACK as received: packed and parsed, so source ids are real."""
    codec = mavlink.MAVLink(None, srcSystem=src, srcComponent=comp)
    msg = mavlink.MAVLink_command_ack_message(command, result, progress, 0, target, 0)
    return codec.decode(bytearray(msg.pack(codec)))


def transaction(**timeouts) -> CommandTransaction:
    return CommandTransaction(
        CommandRequest.of(ARM, 1), VEHICLE, 1, GCS_SYSID, CommandTimeouts(**timeouts) if timeouts else CommandTimeouts()
    )


def test_first_send_has_confirmation_zero_and_accept_ends_it():
    tx = transaction()
    (msg,) = tx.start(now=10.0)
    assert (msg.command, msg.confirmation, msg.param1, msg.target_system) == (ARM, 0, 1.0, VEHICLE)
    assert tx.on_message(ack(mavlink.MAV_RESULT_ACCEPTED), now=10.2) == []
    assert tx.state is TransactionState.ACCEPTED
    assert tx.result.command == "COMPONENT_ARM_DISARM"
    assert tx.result.attempts == 1
    assert tx.result.elapsed_s == pytest.approx(0.2)


def test_retries_increment_confirmation_then_time_out_after_n_attempts():
    tx = transaction(ack_timeout_s=0.5, attempts=3)
    sent = tx.start(0.0)
    assert tx.on_tick(0.49) == []  # not yet due
    sent += tx.on_tick(0.5)
    sent += tx.on_tick(1.0)
    assert [m.confirmation for m in sent] == [0, 1, 2]
    assert tx.on_tick(1.5) == []
    assert tx.state is TransactionState.FAILED
    assert isinstance(tx.error, CommandTimeout)
    assert str(tx.error) == "COMPONENT_ARM_DISARM: no COMMAND_ACK after 3 attempts in 1.5 s"


def test_ack_after_a_retry_counts_attempts():
    tx = transaction(ack_timeout_s=0.5)
    tx.start(0.0)
    tx.on_tick(0.5)
    tx.on_message(ack(mavlink.MAV_RESULT_ACCEPTED), 0.6)
    assert tx.result.attempts == 2


def test_in_progress_stops_resending_and_waits_for_final_ack():
    tx = transaction(ack_timeout_s=0.5, in_progress_timeout_s=4.0)
    tx.start(0.0)
    tx.on_message(ack(mavlink.MAV_RESULT_IN_PROGRESS, progress=40), 0.1)
    assert tx.state is TransactionState.IN_PROGRESS
    assert tx.on_tick(0.6) == [] and tx.on_tick(3.9) == []  # no resend while the vehicle works
    tx.on_message(ack(mavlink.MAV_RESULT_ACCEPTED), 4.0)
    assert tx.state is TransactionState.ACCEPTED
    assert tx.result.progress_pct == 40


def test_in_progress_without_final_ack_times_out():
    tx = transaction(in_progress_timeout_s=2.0)
    tx.start(0.0)
    tx.on_message(ack(mavlink.MAV_RESULT_IN_PROGRESS), 0.1)
    tx.on_tick(2.2)
    assert isinstance(tx.error, CommandTimeout)
    assert "IN_PROGRESS, then no final COMMAND_ACK" in str(tx.error)


@pytest.mark.parametrize(
    ("result", "exc", "text"),
    [
        (mavlink.MAV_RESULT_DENIED, CommandDenied, "refused by vehicle: MAV_RESULT_DENIED"),
        (mavlink.MAV_RESULT_TEMPORARILY_REJECTED, CommandDenied, "MAV_RESULT_TEMPORARILY_REJECTED"),
        (mavlink.MAV_RESULT_FAILED, CommandDenied, "MAV_RESULT_FAILED"),
        (mavlink.MAV_RESULT_UNSUPPORTED, CommandUnsupported, "MAV_RESULT_UNSUPPORTED"),
    ],
)
def test_final_refusals_raise_named_errors(result, exc, text):
    tx = transaction()
    tx.start(0.0)
    tx.on_message(ack(result), 0.1)
    assert isinstance(tx.error, exc)
    assert text in str(tx.error)
    assert str(tx.error).startswith("COMPONENT_ARM_DISARM: ")
    assert tx.error.result.startswith("MAV_RESULT_")


@pytest.mark.parametrize(
    "foreign",
    [
        ack(mavlink.MAV_RESULT_DENIED, command=mavlink.MAV_CMD_DO_SET_MODE),  # another command
        ack(mavlink.MAV_RESULT_DENIED, src=2),  # another vehicle
        ack(mavlink.MAV_RESULT_DENIED, comp=191),  # another component
        ack(mavlink.MAV_RESULT_DENIED, target=42),  # addressed to another GCS
    ],
)
def test_acks_not_for_us_are_ignored(foreign):
    tx = transaction()
    tx.start(0.0)
    assert tx.on_message(foreign, 0.1) == []
    assert tx.state is TransactionState.WAITING_ACK


def test_ack_addressed_to_everyone_counts():
    tx = transaction()
    tx.start(0.0)
    tx.on_message(ack(mavlink.MAV_RESULT_ACCEPTED, target=0), 0.1)
    assert tx.state is TransactionState.ACCEPTED


def test_cancel_fails_with_reason():
    tx = transaction()
    tx.start(0.0)
    tx.cancel("link closed")
    assert isinstance(tx.error, CommandError) and str(tx.error) == "COMPONENT_ARM_DISARM: link closed"


@pytest.mark.parametrize(
    ("kwargs", "text"),
    [
        ({"ack_timeout_s": 0}, "ack_timeout_s must be a positive number, got 0"),
        ({"ack_timeout_s": float("nan")}, "ack_timeout_s must be a positive number, got nan"),
        ({"attempts": 0}, "attempts must be >= 1, got 0"),
        ({"in_progress_timeout_s": -1}, "in_progress_timeout_s must be a positive number, got -1"),
        ({"confirm_timeout_s": float("inf")}, "confirm_timeout_s must be a positive number, got inf"),
    ],
)
def test_bad_timeouts_are_rejected_by_name(kwargs, text):
    with pytest.raises(ValueError, match=text):
        CommandTimeouts(**kwargs)


def test_request_pads_params_and_rejects_too_many():
    assert CommandRequest.of(ARM, 1).params == (1.0, 0, 0, 0, 0, 0, 0)
    with pytest.raises(ValueError, match="COMPONENT_ARM_DISARM: COMMAND_LONG has 7 params, got 8"):
        CommandRequest.of(ARM, *range(8))
    assert command_label(99999) == "command 99999"


# --- over real UDP: retries seen by a silent peer, and every command against the simulator process ------------
def test_retries_reach_the_vehicle_with_the_confirmation_counter_then_time_out():
    from gcs.commands import CommandSender
    from gcs.connection import Connection
    from tests.gcs.udp_peer import UdpPeer
    from tests.harness import free_udp_port, wait_until

    port = free_udp_port()
    with Connection(f"udpin:127.0.0.1:{port}") as conn:
        silent = UdpPeer(port, system_id=1)  # beats, never acknowledges
        try:
            conn.wait_vehicle(1, 2.0)
            sender = CommandSender(conn, 1, timeouts=CommandTimeouts(ack_timeout_s=0.1, attempts=3))
            with pytest.raises(CommandTimeout, match="COMPONENT_ARM_DISARM: no COMMAND_ACK after 3 attempts"):
                sender.send(ARM, 1)
            assert wait_until(lambda: len(silent.of_type("COMMAND_LONG")) == 3, 1.0)
            assert [m.confirmation for m in silent.of_type("COMMAND_LONG")] == [0, 1, 2]
        finally:
            silent.close()


@pytest.fixture(scope="module")
def boat():
    from tests.gcs.sim_fixtures import sim_vehicle

    with sim_vehicle() as (vehicle, _sim):
        yield vehicle


def test_set_mode_is_confirmed_by_heartbeat(boat):
    result = boat.set_mode("MANUAL")
    assert result.command == "DO_SET_MODE" and result.attempts == 1
    assert boat.state.mode == "MANUAL"
    boat.set_mode("hold")
    assert boat.state.mode == "HOLD"


def test_arm_and_disarm_are_confirmed_by_heartbeat(boat):
    boat.set_mode("MANUAL")
    boat.arm()
    assert boat.state.armed is True
    boat.disarm()
    assert boat.state.armed is False
    boat.arm()
    boat.disarm(force=True)
    assert boat.state.armed is False


def test_refusals_name_the_result_and_the_vehicles_reason(boat):
    from gcs.mission_protocol import MISSION

    boat.missions.clear(MISSION)
    before = boat.state.mode
    with pytest.raises(CommandDenied, match=r"MISSION_START: refused by vehicle: MAV_RESULT_\w+ \(.*no mission"):
        boat.start_mission()
    with pytest.raises(CommandDenied, match=r"DO_SET_MODE: refused by vehicle: MAV_RESULT_\w+ \(.*FOLLOW"):
        boat.set_mode("FOLLOW")
    assert boat.state.mode == before


def test_unknown_command_is_unsupported(boat):
    with pytest.raises(CommandUnsupported, match="command 31999: unsupported"):
        boat.commands.sender.send(31999)


def test_mission_commands_after_an_upload(boat):
    from tests.gcs.sim_fixtures import square_mission

    boat.missions.upload(square_mission(6))
    boat.set_current(3)
    assert boat.state.mission_seq == 3
    with pytest.raises(CommandDenied, match=r"DO_SET_MISSION_CURRENT: refused by vehicle"):
        boat.set_current(40)
    assert boat.change_speed(1.2).command == "DO_CHANGE_SPEED"
    boat.set_mode("MANUAL")
    boat.arm()
    boat.start_mission()
    from tests.harness import wait_until

    assert wait_until(lambda: boat.state.mode == "AUTO", 3.0)
    boat.rtl()
    assert wait_until(lambda: boat.state.mode == "RTL", 3.0)
    assert boat.emergency_stop().complete
    assert wait_until(lambda: (boat.state.armed, boat.state.mode) == (False, "HOLD"), 3.0)


@pytest.mark.parametrize(
    ("call", "text"),
    [
        (lambda b: b.change_speed(0), "speed_m_s must be a positive number, got 0"),
        (lambda b: b.change_speed(float("nan")), "speed_m_s must be a positive number, got nan"),
        (lambda b: b.set_current(-1), "seq must be >= 0, got -1"),
        (lambda b: b.set_mode("FLY"), "unknown mode 'FLY': Rover modes are MANUAL, ACRO"),
    ],
)
def test_bad_arguments_fail_before_sending(boat, call, text):
    with pytest.raises(ValueError, match=text):
        call(boat)


def test_set_current_falls_back_to_the_message_on_an_old_vehicle():
    """A vehicle without MAV_CMD_DO_SET_MISSION_CURRENT (UNSUPPORTED) is sent MISSION_SET_CURRENT."""
    from gcs.commands import Commands
    from gcs.connection import Connection
    from tests.gcs.udp_peer import UdpPeer
    from tests.harness import free_udp_port

    def old_vehicle(peer, msg):
        if msg.get_type() == "COMMAND_LONG":
            peer.send(peer.mav.command_ack_encode(msg.command, mavlink.MAV_RESULT_UNSUPPORTED, 0, 0, 255, 190))
        elif msg.get_type() == "MISSION_SET_CURRENT":
            peer.send(peer.mav.mission_current_encode(msg.seq))

    port = free_udp_port()
    with Connection(f"udpin:127.0.0.1:{port}") as conn:
        peer = UdpPeer(port, system_id=1, on_message=old_vehicle)
        try:
            conn.wait_vehicle(1, 2.0)
            result = Commands(conn, 1).set_current(2)
            assert result.command == "MISSION_SET_CURRENT"
            assert [m.seq for m in peer.of_type("MISSION_SET_CURRENT")][:1] == [2]
        finally:
            peer.close()


# --- interoperability: MAVSDK's ActionServer as an independent vehicle ----------------------------------------
@pytest.fixture
def mavsdk_vehicle(request):
    """tests/gcs/mavsdk_vehicle.py in its own process; yields our udpout URL to it."""
    from tests.gcs.mavsdk_vehicle import spawn
    from tests.harness import free_udp_port

    port = free_udp_port()
    with spawn(port, *getattr(request, "param", []), lifetime_s=30.0):
        yield f"udpout:127.0.0.1:{port}"


def test_arm_and_disarm_a_mavsdk_vehicle(mavsdk_vehicle):
    from gcs.commands import Commands
    from gcs.connection import Connection

    with Connection(mavsdk_vehicle) as conn:
        link = conn.wait_vehicle(None, 10.0)
        commands = Commands(conn, link.system_id)
        assert commands.arm().command == "COMPONENT_ARM_DISARM"  # ACK and an armed HEARTBEAT from MAVSDK
        assert commands.disarm(force=True).attempts == 1


@pytest.mark.parametrize("mavsdk_vehicle", [["--refuse-arming"]], indirect=True)
def test_a_mavsdk_vehicle_refusing_to_arm_is_a_named_denial(mavsdk_vehicle):
    from gcs.commands import Commands
    from gcs.connection import Connection

    with Connection(mavsdk_vehicle) as conn:
        link = conn.wait_vehicle(None, 10.0)
        with pytest.raises(CommandDenied, match="COMPONENT_ARM_DISARM: refused by vehicle: MAV_RESULT_TEMPORARILY_REJ"):
            Commands(conn, link.system_id).arm()


def test_endless_in_progress_ends_at_the_overall_bound():
    """A vehicle that answers IN_PROGRESS for ever (issue 8) cannot keep a command waiting past total_timeout_s."""
    tx = transaction(total_timeout_s=8.0)
    tx.start(0.0)
    now = 0.0
    while not tx.done and now < 60.0:
        now += 0.5
        tx.on_message(ack(mavlink.MAV_RESULT_IN_PROGRESS), now)
        tx.on_tick(now)
    assert isinstance(tx.error, CommandTimeout) and now == pytest.approx(8.0)
    assert "no final COMMAND_ACK within the overall bound of 8.0 s" in str(tx.error)
