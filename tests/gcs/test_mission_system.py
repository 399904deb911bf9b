"""Mission transfer end to end with real processes and real MAVLink over UDP on 127.0.0.1: the bundled simulator
(``python -m sim``), directly and through the lossy proxy, and MAVSDK's MissionRawServer as an independent
autopilot (its own process)."""

from __future__ import annotations

import contextlib
import copy
import socket
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.connection import Connection
from gcs.errors import MissionCancelled, MissionRejected, MissionTransferTimeout
from gcs.mission_compare import compare_missions
from gcs.mission_files import load_mission
from gcs.mission_protocol import KEEPS_PREVIOUS, UNCHANGED, MissionTimeouts
from gcs.mission_transfer import MissionClient
from tests.gcs.mavsdk_vehicle import spawn
from tests.harness import free_udp_port, start_sim, wait_until
from tests.lossy_proxy import LinkImpairment, LossyProxy
from usvcore.mission import MissionItem

HOME = (45.7745, 126.678)
SHARED = Path(__file__).resolve().parents[1] / "fixtures" / "missions"
SHARED_FILES = sorted(p.name for p in SHARED.iterdir() if p.suffix in (".txt", ".waypoints", ".plan"))
LOSSY = LinkImpairment(drop=0.2, duplicate=0.05, reorder=0.05)
#: a dead link must fail within the spec bound: 0.3 s x (3 + 1) = 1.2 s per exchange
DEAD_LINK = MissionTimeouts(item_s=0.3, ack_s=0.6, retries=3)


def waypoints(n: int, *, lat0: float = HOME[0], lon0: float = HOME[1]) -> list[MissionItem]:
    """Home then ``n - 1`` waypoints in a 10 x 10 grid of 1e-4 degree cells, with 1e-7 degree detail."""
    items = [MissionItem(0, mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_FRAME_GLOBAL, x=lat0, y=lon0)]
    for seq in range(1, n):
        items.append(
            MissionItem(
                seq, mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                param2=2.0, x=lat0 + 1e-4 * (seq % 10) + 1e-7 * seq, y=lon0 + 1e-4 * (seq // 10 % 10),
            )
        )  # fmt: skip
    return items


@contextlib.contextmanager
def connected(port: int) -> Iterator[Connection]:
    conn = Connection(f"udpout:127.0.0.1:{port}")
    try:
        conn.wait_vehicle(1, timeout_s=15.0)
        yield conn
    finally:
        conn.close()


@pytest.fixture(scope="module")
def sim_ports():
    """One simulator with two shore links: one direct, one behind a lossy proxy (yields the GCS-side ports)."""
    direct, behind_proxy, proxy_port = free_udp_port(), free_udp_port(), free_udp_port()
    links = [f"udpin:127.0.0.1:{direct}", f"udpin:127.0.0.1:{behind_proxy}"]
    with (
        start_sim(links, speedup=2.0, home=HOME),
        LossyProxy(proxy_port, behind_proxy, LinkImpairment(), seed=7, lifetime_s=300) as proxy,
    ):
        yield direct, proxy_port, proxy


@pytest.fixture(scope="module")
def sim(sim_ports) -> Iterator[MissionClient]:
    direct, _, _ = sim_ports
    with connected(direct) as conn:
        yield MissionClient(conn, 1)


@pytest.fixture
def lossy(sim_ports) -> Iterator[tuple[Connection, LossyProxy]]:
    _, proxy_port, proxy = sim_ports
    proxy.set_drop(0.0)
    proxy.impairment = LinkImpairment()
    with connected(proxy_port) as conn:
        yield conn, proxy
    proxy.impairment = LinkImpairment()


def assert_holds(client: MissionClient, expected: list[MissionItem], *, home_replaced: bool = True) -> None:
    """The vehicle's mission, downloaded, is ``expected`` (allowing for what the wire and the vehicle do)."""
    held = client.download()
    assert compare_missions(expected, held, home_replaced=home_replaced) == []


# --- the simulator, direct link ---------------------------------------------------------------------------------
@pytest.mark.parametrize("name", SHARED_FILES)
def test_shared_missions_upload_verify_and_download_against_simulator(sim, name):
    plan = load_mission(SHARED / name)
    report = sim.upload(plan.items)
    assert report.verified and report.ack_received and report.items == len(plan.items)
    held = sim.download()
    assert len(held) == len(plan.items)
    assert (round(held[0].x, 5), round(held[0].y, 5)) == HOME  # ArduPilot-style: item 0 is the vehicle's home
    assert compare_missions(plan.items, held) == []


def test_500_items_upload_download_clear_set_current_against_simulator(sim):
    items = waypoints(500)
    done = []
    report = sim.upload(items, progress=lambda n, total: done.append((n, total)))
    assert report.verified and report.int_form and report.items == 500 and done[-1] == (500, 500)
    held = sim.download()
    assert len(held) == 500 and abs(held[499].x - items[499].x) < 1.5e-7
    assert held[499].frame == mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT  # *_INT frame returned plain, as ArduPilot
    sim.set_current(42)
    sim.clear()
    assert len(sim.download()) == 1  # only home is left


def test_rejected_item_leaves_the_previous_mission_on_the_vehicle(sim):
    previous = waypoints(6)
    sim.upload(previous)
    bad = waypoints(10)
    bad[7] = MissionItem(7, mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_FRAME_GLOBAL, x=123.0, y=HOME[1])
    with pytest.raises(MissionRejected) as info:
        sim.upload(bad, check_items=False)  # let the vehicle judge it
    err = info.value
    assert err.item_seq == 7 and err.result == "MAV_MISSION_INVALID_PARAM5_X" and err.vehicle_state == KEEPS_PREVIOUS
    assert str(err) == (
        "vehicle rejected item 7 (NAV_WAYPOINT): MAV_MISSION_INVALID_PARAM5_X; the vehicle keeps its previous mission"
    )
    assert_holds(sim, previous)


def test_cancelled_upload_leaves_the_previous_mission(sim):
    previous = waypoints(4)
    sim.upload(previous)
    cancel = threading.Event()

    def cancel_half_way(done: int, total: int) -> None:
        if done >= total // 2:
            cancel.set()

    with pytest.raises(MissionCancelled) as info:
        sim.upload(waypoints(300), progress=cancel_half_way, cancel=cancel)
    assert info.value.vehicle_state == KEEPS_PREVIOUS
    assert_holds(sim, previous)


# --- the simulator through the lossy proxy ----------------------------------------------------------------------
def test_upload_and_download_complete_and_verify_through_20_percent_loss(lossy, sim):
    conn, proxy = lossy
    client = MissionClient(conn, 1)
    items = waypoints(120)
    before = copy.deepcopy(proxy.stats)
    proxy.impairment = LOSSY
    report = client.upload(items)
    held = client.download()
    proxy.impairment = LinkImpairment()
    assert report.verified and report.items == 120
    assert compare_missions(items, held) == []
    now = proxy.stats
    lost = now.to_forward.dropped + now.to_listen.dropped - before.to_forward.dropped - before.to_listen.dropped
    assert lost > 50
    assert (
        now.to_listen.duplicated > before.to_listen.duplicated and now.to_listen.reordered > before.to_listen.reordered
    )
    assert report.resends + report.repeated_requests > 0  # the loss was felt and recovered from
    assert_holds(sim, items)  # and the direct link sees the same mission


def test_500_item_download_completes_through_20_percent_loss(lossy, sim):
    conn, proxy = lossy
    items = waypoints(500)
    sim.upload(items)  # over the direct link
    dropped_before = proxy.stats.to_listen.dropped + proxy.stats.to_forward.dropped
    proxy.impairment = LOSSY
    held = MissionClient(conn, 1).download()
    proxy.impairment = LinkImpairment()
    assert compare_missions(items, held) == []
    assert proxy.stats.to_listen.dropped + proxy.stats.to_forward.dropped - dropped_before > 100


def test_100_items_up_and_back_over_a_sik_radio_with_latency_and_loss():
    """A simulator whose only link is a SiK radio (sim.radio_model: 57.6 kbit/s serial, 252-byte packets, 2 KB
    buffer, 120 ms more each way, 10 % packet loss in bursts) carrying its telemetry as well: the upload verifies and
    a separate read-back returns the same mission. Bounded by the transfers' own limits (MissionTimeouts.total_s)."""
    port = free_udp_port()
    with (
        start_sim([f"udpin:127.0.0.1:{port},radio=sik:latency_ms=120,loss=0.1,seed=3"], home=HOME) as process,
        connected(port) as conn,
    ):
        assert process.links == [f"udpin:127.0.0.1:{port},radio=sik"]
        client = MissionClient(conn, 1)
        items = waypoints(100)
        report = client.upload(items)
        assert report.verified and report.items == 100
        assert report.resends + report.repeated_requests > 0  # the radio did lose some of it
        held = client.download()
        assert compare_missions(items, held) == []


@pytest.mark.parametrize("operation", ["upload", "download"])
def test_dead_link_fails_cleanly_in_bounded_time_and_says_why(lossy, sim, operation):
    conn, proxy = lossy
    previous = waypoints(5)
    sim.upload(previous)
    proxy.set_drop(1.0)
    client = MissionClient(conn, 1, timeouts=DEAD_LINK)
    started = time.monotonic()
    with pytest.raises(MissionTransferTimeout) as info:
        client.upload(waypoints(50)) if operation == "upload" else client.download()
    elapsed = time.monotonic() - started
    assert DEAD_LINK.give_up_s <= elapsed < DEAD_LINK.give_up_s + 2.0
    if operation == "upload":
        assert str(info.value).startswith("no MISSION_REQUEST for MISSION_COUNT 50 after ")
        assert info.value.vehicle_state == KEEPS_PREVIOUS
    else:
        assert str(info.value).startswith("no MISSION_COUNT after ")
        assert info.value.vehicle_state == UNCHANGED
    assert_holds(sim, previous)


def test_link_outage_mid_upload_leaves_nothing_half_uploaded(lossy, sim):
    conn, proxy = lossy
    previous = waypoints(7)
    sim.upload(previous)

    def cut_at_100(done: int, total: int) -> None:
        if done >= 100:
            proxy.set_drop(1.0)

    with pytest.raises(MissionTransferTimeout) as info:
        MissionClient(conn, 1, timeouts=DEAD_LINK).upload(waypoints(200), progress=cut_at_100)
    assert "vehicle stopped requesting items after item" in str(info.value)
    assert info.value.vehicle_state == KEEPS_PREVIOUS
    # The simulator gives up on the stalled upload itself (its own re-request retries) and keeps the old one.
    assert_holds(sim, previous)


# --- MAVSDK's MissionRawServer as an independent autopilot -------------------------------------------------------
@pytest.fixture(scope="module")
def mavsdk():
    port = free_udp_port()
    with spawn(port) as process, connected(port) as conn:
        yield MissionClient(conn, 1), process


@pytest.mark.parametrize("name", SHARED_FILES)
def test_shared_missions_against_mavsdk_autopilot(mavsdk, name):
    client, _ = mavsdk
    plan = load_mission(SHARED / name)
    report = client.upload(plan.items)
    assert report.verified and report.ack_received
    held = client.download()
    assert compare_missions(plan.items, held, home_replaced=False) == []  # MAVSDK keeps item 0 as sent


#: longer than MAVSDK's download session lives without a request: SendOutgoingMission gives up after its timeout
#: (0.5 s) has expired 4 more times, ~2 s after the last item it sent
MAVSDK_SESSION_OUTLIVED_S = 4.0


def test_download_survives_mavsdk_dropping_its_session_while_the_client_is_starved(mavsdk):
    """The client stalls (its thread held in a progress callback, as a starved CI worker is) longer than MAVSDK's
    session lives: MAVSDK drops it and ignores further requests, so the download must start a new session with
    MISSION_REQUEST_LIST (and, MAVSDK serving a new session's items from 0 only, ask for every item again)."""
    client, process = mavsdk
    items = waypoints(6, lat0=-35.0, lon0=149.0)
    assert client.upload(items).verified
    stalled = threading.Event()

    def starve(done: int, total: int) -> None:
        if done == 3 and not stalled.is_set():
            stalled.set()
            time.sleep(MAVSDK_SESSION_OUTLIVED_S)  # the stall itself, not a wait for a condition

    slow = MissionClient(client.conn, 1, download_window=1)  # one request out when the stall begins
    held = slow.download(progress=starve)
    assert stalled.is_set() and process.poll() is None
    assert compare_missions(items, held, home_replaced=False) == []


def test_500_items_against_mavsdk_autopilot(mavsdk):
    client, _ = mavsdk
    items = waypoints(500, lat0=-35.0, lon0=149.0)
    report = client.upload(items)
    assert report.verified and report.int_form
    held = client.download()
    assert len(held) == 500 and compare_missions(items, held, home_replaced=False) == []
    client.clear()
    assert client.download() == []


# --- the proxy itself -------------------------------------------------------------------------------------------
def test_lossy_proxy_drops_at_the_configured_rate_and_dead_mode_drops_all():
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    sink.settimeout(0.3)
    source = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    listen = free_udp_port()
    got: list[bytes] = []

    def drain() -> None:
        with contextlib.suppress(TimeoutError):
            while True:
                got.append(sink.recv(100))

    try:
        with LossyProxy(listen, sink.getsockname()[1], LinkImpairment(drop=0.2), seed=1, lifetime_s=20) as proxy:
            reader = threading.Thread(target=drain)
            reader.start()
            for k in range(1000):
                source.sendto(b"%d" % k, ("127.0.0.1", listen))
                if k % 20 == 0:
                    time.sleep(0.002)  # let the proxy keep up (socket buffers are finite)
            assert wait_until(lambda: proxy.stats.to_forward.received == 1000, 5.0)
            reader.join(5.0)
            assert 740 <= len(got) <= 860  # 20 % dropped, +- 4 sigma
            assert len(got) == proxy.stats.to_forward.forwarded == 1000 - proxy.stats.to_forward.dropped
            proxy.set_drop(1.0)
            source.sendto(b"x", ("127.0.0.1", listen))
            with pytest.raises(TimeoutError):
                sink.recv(100)
    finally:
        sink.close()
        source.close()


def test_lossy_proxy_rejects_bad_probabilities():
    with pytest.raises(ValueError, match=r"LinkImpairment.drop must be a probability in \[0, 1\], got 1.5"):
        LinkImpairment(drop=1.5)
