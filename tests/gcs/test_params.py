"""Parameters: the protocol state machines with a fake clock (one test per retry / timeout / refusal path), then
the ParamClient against the simulator process over real UDP, directly and through a 20 %-loss radio."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.connection import Connection
from gcs.errors import GcsError, ParamError, ParamRejected, ParamTimeout
from gcs.params import ParamClient, ParamFetch, ParamRead, ParamSet, ParamTimeouts, check_name
from tests.gcs.sim_fixtures import HOME, sim_vehicle
from tests.harness import free_udp_port, start_sim
from tests.lossy_proxy import LinkImpairment, LossyProxy

VEHICLE = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
OTHER = mavlink.MAVLink(None, srcSystem=2, srcComponent=1)
REAL32, INT8 = mavlink.MAV_PARAM_TYPE_REAL32, mavlink.MAV_PARAM_TYPE_INT8
FAST = ParamTimeouts(resend_s=0.5, attempts=3, quiet_s=0.2, window=2)


def value(name, v, index=0, count=3, param_type=REAL32, sender=VEHICLE):
    msg = mavlink.MAVLink_param_value_message(name.encode(), v, param_type, count, index)
    msg.pack(sender)
    return msg


def statustext(text):
    msg = mavlink.MAVLink_statustext_message(mavlink.MAV_SEVERITY_WARNING, text.encode())
    msg.pack(VEHICLE)
    return msg


# --- pure state machines, fake clock ------------------------------------------------------------------------
def test_read_resends_then_times_out_naming_the_parameter():
    tx = ParamRead("WP_SPEED", target_system=1, timeouts=FAST)
    sent = tx.start(0.0)
    assert [m.get_type() for m in sent] == ["PARAM_REQUEST_READ"] and sent[0].param_id == "WP_SPEED"
    assert sent[0].param_index == -1  # by name
    assert tx.on_tick(0.4) == []  # not yet due
    assert len(tx.on_tick(0.5)) == 1 and len(tx.on_tick(1.0)) == 1  # the 2nd and 3rd send
    assert tx.on_tick(1.5) == [] and tx.done
    assert isinstance(tx.error, ParamTimeout)
    assert str(tx.error) == "WP_SPEED: no PARAM_VALUE after 3 PARAM_REQUEST_READ in 1.5 s (does the vehicle have it?)"


def test_read_takes_only_its_own_name_from_its_own_vehicle():
    tx = ParamRead("WP_SPEED", target_system=1, timeouts=FAST)
    tx.start(0.0)
    tx.on_message(value("WP_RADIUS", 2.0), 0.1)
    tx.on_message(value("WP_SPEED", 9.0, sender=OTHER), 0.1)
    assert not tx.done
    tx.on_message(value("WP_SPEED", 1.5, index=2, count=60), 0.2)
    assert tx.done and tx.error is None
    assert (tx.result.name, tx.result.value, tx.result.index, tx.result.count) == ("WP_SPEED", 1.5, 2, 60)
    assert tx.result.type == "MAV_PARAM_TYPE_REAL32" and not tx.result.is_integer


def test_set_is_confirmed_by_the_echo_of_the_value():
    tx = ParamSet("FS_GCS_ENABLE", 2, param_type=INT8, target_system=1, timeouts=FAST)
    sent = tx.start(0.0)
    assert sent[0].get_type() == "PARAM_SET" and (sent[0].param_value, sent[0].param_type) == (2.0, INT8)
    assert len(tx.on_tick(0.5)) == 1  # resent: the first was lost
    tx.on_message(value("FS_GCS_ENABLE", 2.0, param_type=INT8), 0.6)
    assert tx.done and tx.error is None and tx.result.value == 2.0 and tx.result.is_integer


def test_set_compares_as_float32_the_wire_type():
    tx = ParamSet("WP_RADIUS", 0.1, target_system=1, timeouts=FAST)
    tx.start(0.0)
    tx.on_message(value("WP_RADIUS", 0.1), 0.1)  # 0.1 came back as float32 0.10000000149...
    assert tx.done and tx.error is None


def test_refused_set_names_the_value_kept_and_the_vehicles_reason():
    tx = ParamSet("WP_SPEED", 99.0, target_system=1, timeouts=FAST)
    tx.start(0.0)
    tx.on_message(statustext("Param set refused: WP_SPEED: 99 is outside the allowed range [0, 20]"), 0.1)
    tx.on_message(value("WP_SPEED", 1.5), 0.1)
    assert tx.done and isinstance(tx.error, ParamRejected) and tx.error.value == 1.5
    assert str(tx.error) == (
        "WP_SPEED: vehicle kept 1.5 instead of 99: Param set refused: WP_SPEED: 99 is outside the allowed range [0, 20]"
    )


def test_unanswered_set_says_the_value_is_unknown():
    tx = ParamSet("WP_SPEED", 2.0, target_system=1, timeouts=FAST)
    tx.start(0.0)
    for now in (0.5, 1.0, 1.5):
        tx.on_tick(now)
    assert isinstance(tx.error, ParamTimeout) and str(tx.error).endswith("the value is unknown")


def test_fetch_re_requests_the_missing_indices_when_the_stream_pauses():
    tx = ParamFetch(target_system=1, timeouts=FAST)
    assert [m.get_type() for m in tx.start(0.0)] == ["PARAM_REQUEST_LIST"]
    tx.on_message(value("A", 1.0, index=0, count=5), 0.1)
    tx.on_message(value("D", 4.0, index=3, count=5), 0.1)
    tx.on_message(value("A", 1.0, index=0, count=5), 0.1)  # a duplicate changes nothing
    assert tx.progress == (2, 5)
    asked = tx.on_tick(0.31)  # quiet for quiet_s: ask for the lowest missing, a window of 2
    assert [(m.get_type(), m.param_index, m.param_id) for m in asked] == [
        ("PARAM_REQUEST_READ", 1, ""),
        ("PARAM_REQUEST_READ", 2, ""),
    ]
    tx.on_message(value("B", 2.0, index=1, count=5), 0.35)
    tx.on_message(value("X", 7.0, index=65535, count=5), 0.35)  # the broadcast echo of someone's set: no index
    tx.on_message(value("C", 3.0, index=2, count=5), 0.36)
    assert [m.param_index for m in tx.on_tick(0.6)] == [4]
    tx.on_message(value("E", 5.0, index=4, count=5), 0.7)
    assert tx.done and tx.error is None and list(tx.result) == ["A", "B", "C", "D", "E"]
    assert tx.re_requests == 3


def test_fetch_resends_the_list_request_then_fails_when_nothing_answers():
    tx = ParamFetch(target_system=1, timeouts=FAST)
    tx.start(0.0)
    assert [m.get_type() for m in tx.on_tick(0.5)] == ["PARAM_REQUEST_LIST"]
    tx.on_tick(1.0)
    assert tx.on_tick(1.5) == [] and isinstance(tx.error, ParamTimeout)
    assert str(tx.error) == "no PARAM_VALUE after 3 PARAM_REQUEST_LIST in 1.5 s"


def test_fetch_that_stalls_says_how_many_are_missing():
    tx = ParamFetch(target_system=1, timeouts=FAST)
    tx.start(0.0)
    tx.on_message(value("A", 1.0, index=0, count=4), 0.1)
    now = 0.1
    while not tx.done and now < 10.0:
        now += 0.05
        tx.on_tick(now)
    assert isinstance(tx.error, ParamTimeout) and str(tx.error).startswith("3 of 4 parameters still missing after 1.")
    assert 1.6 <= now <= 1.65  # give_up_s (1.5 s) after the last new value


@pytest.mark.parametrize(
    ("call", "text"),
    [
        (lambda: check_name(""), "parameter name must be a non-empty string, got ''"),
        (lambda: check_name("A" * 17), "parameter name 'AAAAAAAAAAAAAAAAA' must be 1..16 printable ASCII characters"),
        (lambda: check_name("WP_SPÉED"), "must be 1..16 printable ASCII"),
        (lambda: ParamSet("WP_SPEED", float("nan"), target_system=1), "WP_SPEED: value must be a finite"),
        (
            lambda: ParamSet("WP_SPEED", "2", target_system=1),  # type: ignore[arg-type]  # a str on purpose
            "WP_SPEED: value must be a finite number, got '2'",
        ),
        (lambda: ParamTimeouts(resend_s=0), r"ParamTimeouts.resend_s must be a positive number of seconds, got 0"),
        (lambda: ParamTimeouts(attempts=0), r"ParamTimeouts.attempts must be an integer >= 1, got 0"),
    ],
)
def test_bad_arguments_are_named(call, text):
    with pytest.raises(ValueError, match=text):
        call()


def test_param_errors_belong_to_the_family():
    assert issubclass(ParamTimeout, ParamError) and issubclass(ParamRejected, ParamError)
    assert issubclass(ParamError, GcsError)


def test_timeouts_fit_a_slow_link_and_never_shrink():
    """On a 0.6 s radio path a request is not resent within two round trips, nor a fetch's stream taken for quiet
    within one; on a quick link (or an unknown one) the protocol's values stand."""
    base = ParamTimeouts()
    slow = base.fitted(0.6)
    assert (slow.resend_s, slow.quiet_s, slow.attempts) == (pytest.approx(1.2), 0.6, base.attempts)
    assert slow.give_up_s == pytest.approx(1.2 * base.attempts)
    assert base.fitted(0.01) is base and base.fitted(None) is base and base.fitted(float("nan")) is base


def test_the_client_fits_the_longer_of_the_links_round_trip_and_its_own():
    client = ParamClient(None, 1, link_rtt_s=lambda: 0.3)  # no I/O in this test: no connection
    assert client.round_trip_s() == 0.3 and client._target()["timeouts"].resend_s == pytest.approx(0.6)
    client._sample(0.8)
    assert client.round_trip_s() == 0.8  # its own answers were slower than the link's TIMESYNC
    assert ParamClient(None, 1).round_trip_s() is None


# --- against the simulator process ------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def boat():
    with sim_vehicle() as (vehicle, _sim):
        yield vehicle


def test_fetch_all_read_and_set_against_the_simulator(boat):
    seen: list[tuple[int, int]] = []
    table = boat.params.fetch_all(progress=lambda n, total: seen.append((n, total)))
    count = table["WP_SPEED"].count
    assert len(table) == count > 30 and seen[-1] == (count, count)
    assert sorted(v.index for v in table.values()) == list(range(count))
    assert table["FS_GCS_ENABLE"].type == "MAV_PARAM_TYPE_INT8"
    held = boat.params.set("WP_SPEED", 2.25)
    assert (held.name, held.value) == ("WP_SPEED", 2.25)
    assert boat.params.get("WP_SPEED") == 2.25  # read back by a separate request
    assert boat.params.set("FS_GCS_ENABLE", 2).value == 2.0  # an integer parameter, float-cast on the wire
    boat.params.set("FS_GCS_ENABLE", 0)


def test_refused_set_against_the_simulator_names_the_range(boat):
    before = boat.params.get("WP_SPEED")
    with pytest.raises(ParamRejected) as info:
        boat.params.set("WP_SPEED", 99.0)
    assert info.value.value == before and info.value.name == "WP_SPEED"
    assert "vehicle kept" in str(info.value) and "Param set refused: WP_SPEED: 99" in str(info.value)
    assert boat.params.get("WP_SPEED") == before


def test_unknown_parameter_times_out_in_bounded_time(boat):
    client = ParamClient(boat.conn, boat.system_id, timeouts=ParamTimeouts(resend_s=0.2, attempts=2))
    with pytest.raises(ParamTimeout, match=r"NO_SUCH_PARAM: no PARAM_VALUE after 2 PARAM_REQUEST_READ"):
        client.read("NO_SUCH_PARAM")


def test_fetch_all_and_set_through_a_20_percent_loss_radio():
    sim_port, proxy_port = free_udp_port(), free_udp_port()
    lossy = LinkImpairment(drop=0.2, duplicate=0.05, reorder=0.05)
    with (
        start_sim([f"udpin:127.0.0.1:{sim_port}"], speedup=5.0, home=HOME),
        LossyProxy(proxy_port, sim_port, lossy, seed=5, lifetime_s=60) as proxy,
        Connection(f"udpout:127.0.0.1:{proxy_port}") as conn,
    ):
        conn.wait_vehicle(1, 10.0)
        client = ParamClient(conn, 1)
        dropped_before = proxy.stats.to_listen.dropped
        table = client.fetch_all()
        held = client.set("CRUISE_SPEED", 1.25)
        dropped = proxy.stats.to_listen.dropped - dropped_before
    assert len(table) == table["CRUISE_SPEED"].count
    assert held.value == 1.25
    assert dropped > 5  # the loss was real: some PARAM_VALUEs had to be asked for again


def test_vehicle_passes_each_capabilitys_timeouts_on(boat):
    from gcs.commands import CommandTimeouts
    from gcs.mission_protocol import MissionTimeouts
    from gcs.vehicle import Vehicle

    commands, missions, params = CommandTimeouts(confirm_timeout_s=1.5), MissionTimeouts(item_s=0.7), FAST
    other = Vehicle(boat.conn, boat.system_id, command_timeouts=commands, mission_timeouts=missions,
                    param_timeouts=params)  # fmt: skip
    try:
        assert other.commands.sender.timeouts is commands and other.commands.confirm_timeout_s == 1.5
        assert other.missions.timeouts is missions and other.params.timeouts is params
        assert other.params.get("WP_RADIUS") > 0
    finally:
        other.close()


# --- a hostile vehicle cannot keep a fetch going (issue 8) -------------------------------------------------------
def test_fetch_refuses_an_announced_count_no_autopilot_has():
    tx = ParamFetch(target_system=1, timeouts=FAST)
    tx.start(0.0)
    tx.on_message(value("P0", 1.0, index=0, count=65535), 0.1)
    assert tx.done and isinstance(tx.error, ParamError)
    assert "announces 65535 parameters, more than the 10000 any autopilot has" in str(tx.error)


def test_fetch_of_endless_new_values_ends_at_its_overall_bound():
    timeouts = ParamTimeouts(resend_s=0.5, attempts=3, quiet_s=0.2, window=2, fetch_total_s=5.0)
    tx = ParamFetch(target_system=1, timeouts=timeouts)
    tx.start(0.0)
    now, index = 0.0, 0
    while tx.running and now < 60.0:  # a new value every 10 ms: progress for ever, never complete
        now += 0.01
        tx.on_message(value(f"P{index}", 1.0, index=index, count=9000), now)
        tx.on_tick(now)
        index += 1
    assert isinstance(tx.error, ParamTimeout) and now == pytest.approx(5.0, abs=0.02)
    assert "of 9000 parameters in 5.0 s, the overall bound (fetch_total_s): gave up" in str(tx.error)


def test_a_nan_value_from_the_vehicle_is_marked_invalid():
    tx = ParamRead("WP_SPEED", target_system=1, timeouts=FAST)
    tx.start(0.0)
    tx.on_message(value("WP_SPEED", float("nan")), 0.1)
    assert tx.result.problem == "value nan is not a finite number"
    good = ParamRead("WP_SPEED", target_system=1, timeouts=FAST)
    good.start(0.0)
    good.on_message(value("WP_SPEED", 2.0), 0.1)
    assert good.result.problem is None
