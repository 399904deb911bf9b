"""The mission protocol of the real simulator process over a bad radio link: a seeded UDP proxy
(``tests/lossy_proxy.py``) between a ground station and the simulator drops, duplicates and reorders datagrams.

- With 15 % loss each way (plus duplicates and reordering) an upload still completes, driven by the vehicle's
  re-requests (wall clock, ``--mission-timeout``), and the download returns it identical.
- When the uploader goes silent in the middle of an upload, the vehicle re-requests the missing item on its timer
  (``--mission-timeout``, shortened here), gives up with OPERATION_CANCELLED after its retries, keeps the old
  mission, and accepts the next upload (it is not stuck "in progress").
"""

from __future__ import annotations

import itertools
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim.mission_server import DEFAULT_MAX_RETRIES
from tests.harness import free_udp_port, start_sim
from tests.lossy_proxy import LinkImpairment, LossyProxy
from tests.sim.peer import Peer
from usvcore.geo import LocalFrame
from usvcore.mission import PLAIN_FRAME, MissionItem

HOME = (45.7745, 126.678)


def on_grid(value_deg: float) -> float:
    """A coordinate that MISSION_ITEM_INT carries exactly (1e-7 deg steps)."""
    return round(value_deg * 1e7) / 1e7


def mission(n_waypoints: int) -> list[MissionItem]:
    frame = LocalFrame(*HOME)
    home = MissionItem(
        seq=0, command=mavlink.MAV_CMD_NAV_WAYPOINT, frame=mavlink.MAV_FRAME_GLOBAL, x=HOME[0], y=HOME[1]
    )
    items = [home]
    for i in range(1, n_waypoints + 1):
        lat, lon = frame.to_wgs84(20.0 * i, 15.0 * (i % 3))
        frame_id = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT if i % 2 else mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT
        items.append(
            MissionItem(
                seq=i,
                command=mavlink.MAV_CMD_NAV_WAYPOINT,
                frame=frame_id,
                x=on_grid(lat),
                y=on_grid(lon),
                z=float(i),
                param2=0.5 * i,
            )  # fmt: skip
        )
    return items


def as_downloaded(items: list[MissionItem]) -> list[MissionItem]:
    """What a download returns for ``items`` (ArduPilot): home at 0 flagged current, plain frames."""
    home = MissionItem(seq=0, command=mavlink.MAV_CMD_NAV_WAYPOINT, frame=mavlink.MAV_FRAME_GLOBAL, current=1,
                       x=on_grid(HOME[0]), y=on_grid(HOME[1]))  # fmt: skip
    rest = [MissionItem(**{**vars(i), "frame": PLAIN_FRAME.get(i.frame, i.frame)}) for i in items[1:]]
    return [home, *rest]


def assert_same(downloaded: list[MissionItem], expected: list[MissionItem]) -> None:
    assert len(downloaded) == len(expected)
    for got, want in zip(downloaded, expected, strict=True):
        # home altitude is the vehicle's own
        assert (got.seq, got.command, got.frame, got.current, got.x, got.y) == (
            want.seq, want.command, want.frame, want.current, want.x, want.y
        )  # fmt: skip
        if got.seq:
            assert got == want


@pytest.mark.timeout(60)
def test_upload_and_download_survive_loss_duplicates_and_reordering():
    sim_port, proxy_port = free_udp_port(), free_udp_port()
    bad_radio = LinkImpairment(drop=0.15, duplicate=0.1, reorder=0.1, reorder_delay_s=0.05)
    with (
        start_sim(links=[f"udpin:127.0.0.1:{sim_port}"], home=HOME, speedup=5.0,
                  extra_args=("--mission-timeout", "0.5")) as sim,  # the spec's 1.5 s only makes the test slower
        LossyProxy(proxy_port, sim_port, bad_radio, seed=11) as proxy,
        Peer(proxy_port) as gcs,
    ):  # fmt: skip
        gcs.heartbeats(True)
        gcs.wait("HEARTBEAT", timeout_s=10)
        items = mission(8)
        ack = gcs.upload_mission(items)
        assert ack.type == mavlink.MAV_MISSION_ACCEPTED
        assert_same(gcs.download_mission(timeout_s=0.5, retries=20), as_downloaded(items))
        assert proxy.stats.to_forward.dropped > 0 and proxy.stats.to_listen.dropped > 0
        assert sim.poll() is None


@pytest.mark.timeout(60)
def test_link_outage_mid_upload_times_out_on_the_vehicle_and_keeps_the_old_mission():
    item_timeout_s = 0.3  # --mission-timeout: the spec's 1.5 s would make this test wait 9 s
    sim_port, proxy_port = free_udp_port(), free_udp_port()
    with (
        start_sim(links=[f"udpin:127.0.0.1:{sim_port}"], home=HOME, speedup=5.0,
                  extra_args=("--mission-timeout", f"{item_timeout_s:g}")) as sim,
        LossyProxy(proxy_port, sim_port, LinkImpairment(), seed=3) as proxy,
        Peer(proxy_port) as gcs,
    ):  # fmt: skip
        gcs.heartbeats(True)
        gcs.wait("HEARTBEAT", timeout_s=10)
        old = mission(3)
        assert gcs.upload_mission(old).type == mavlink.MAV_MISSION_ACCEPTED

        new = mission(6)
        since = gcs.mark()
        gcs.send(mavlink.MAVLink_mission_count_message(1, 1, len(new), mavlink.MAV_MISSION_TYPE_MISSION))
        for seq in (0, 1):
            request = gcs.wait("MISSION_REQUEST_INT", lambda m, s=seq: m.seq == s, timeout_s=5, since=since).msg
            gcs.send(new[request.seq].to_int_message(1, 1))
        first = gcs.wait("MISSION_REQUEST_INT", lambda m: m.seq == 2, timeout_s=5, since=since)
        # the uploader goes silent: the vehicle asks again every item timeout, max_retries times, then cancels
        ack = gcs.wait("MISSION_ACK", timeout_s=item_timeout_s * (DEFAULT_MAX_RETRIES + 1) + 5, since=first.index)
        assert ack.msg.type == mavlink.MAV_MISSION_OPERATION_CANCELLED
        asks = [r for r in gcs.received[first.index : ack.index] if r.msg.get_type() == "MISSION_REQUEST_INT"]
        assert [r.msg.seq for r in asks] == [2] * (DEFAULT_MAX_RETRIES + 1)
        gaps = [b.at_s - a.at_s for a, b in itertools.pairwise([*asks, ack])]
        assert min(gaps) >= item_timeout_s * 0.9, gaps  # re-requested on the timer, not at once

        proxy.set_drop(1.0)  # then the radio goes quiet too, briefly
        time.sleep(0.5)
        proxy.set_drop(0.0)
        assert_same(gcs.download_mission(retries=3), as_downloaded(old))
        assert gcs.upload_mission(new).type == mavlink.MAV_MISSION_ACCEPTED  # not DENIED: nothing is in progress
        assert_same(gcs.download_mission(), as_downloaded(new))
        assert sim.poll() is None
