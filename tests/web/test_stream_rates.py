"""Telemetry that fits the radio, through the real simulator behind its SiK radio model (57.6 kbit/s serial,
120 ms more each way, 10 % packet loss in bursts): position reaches the app at 2 Hz or more; when the shore radio's
buffer fills (RADIO_STATUS txbuf: here our own flood of frames toward the boat) the app asks for slower streams and
the flight controller sends less; once the buffer is free again the app asks for the full rates back."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim.process import free_udp_port, start_sim
from tests.web.conftest import app_state, log_in, make_client
from tests.web.shore import wait_for
from web.fleet import Fleet

HOME = (45.7745, 126.678)
RADIO = "radio=sik:latency_ms=120,loss=0.1,burst=3,seed=11"


@pytest.fixture(scope="module")
def radio_rig(tmp_path_factory) -> Iterator[TestClient]:
    port = free_udp_port()
    db = Path(tmp_path_factory.mktemp("shore")) / "shore.sqlite3"
    with start_sim([f"udpin:127.0.0.1:{port},{RADIO}"], home=HOME), \
            make_client(db, [f"udpout:127.0.0.1:{port}"]) as client:  # fmt: skip
        log_in(client)
        wait_for(lambda: client.get("/api/vehicles/1").status_code == 200, 60.0, "the simulator's HEARTBEAT")
        wait_for(lambda: client.get("/api/vehicles/1").json()["link"]["txbuf"] is not None, 30.0, "RADIO_STATUS")
        yield client


def rate_hz(client: TestClient, kind: str, seconds: float) -> float:
    """Messages of ``kind`` from the boat per second as the app receives them, over ``seconds``."""
    conn = app_state(client).ctx.fleet.connections[0]
    count = [0]

    def on(msg) -> None:
        if msg.get_srcSystem() == 1:
            count[0] += 1

    unsubscribe = conn.subscribe(on, [kind])
    started = time.monotonic()
    try:
        time.sleep(seconds)  # counting over a fixed span (a rate), not waiting for a condition
    finally:
        unsubscribe()
    return count[0] / (time.monotonic() - started)


def governor(client: TestClient):
    fleet = app_state(client).ctx.fleet
    return fleet.stream_governors[fleet.connections[0]]


def test_position_reaches_the_app_at_2_hz_or_more(radio_rig):
    assert governor(radio_rig).plan.fits
    assert rate_hz(radio_rig, "GLOBAL_POSITION_INT", 10.0) >= 2.0


def test_a_filling_radio_buffer_slows_the_streams_and_they_recover(radio_rig):
    client = radio_rig
    gov = governor(client)
    full = dict(gov.plan.rates_hz)
    before = rate_hz(client, "ATTITUDE", 5.0)
    conn = app_state(client).ctx.fleet.connections[0]
    stop = threading.Event()

    def flood() -> None:  # ~15 KB/s toward the boat, more than the radio can carry: its buffer fills
        for _ in range(20_000):  # bounded
            if stop.is_set():
                return
            for _ in range(50):
                conn.send(mavlink.MAVLink_named_value_float_message(0, b"flood", 1.0))
            stop.wait(0.1)

    thread = threading.Thread(target=flood, daemon=True)
    thread.start()
    try:
        wait_for(lambda: gov.plan.level < 0.5, 30.0, "the app to slow the streams")
        page = client.get("/api/vehicles/1").json()
        assert page["link"]["streams"]["level"] < 1.0
        seen: list[float] = []

        def slower() -> bool:
            seen.append(rate_hz(client, "ATTITUDE", 3.0))
            return seen[-1] < before * 0.6

        # the request may wait behind the flood (it is sent again each second): the flight controller obeys it
        wait_for(slower, 30.0, f"ATTITUDE slower than 0.6 x {before:.1f} Hz")
    finally:
        stop.set()
        thread.join(5.0)
    assert gov.plan.rates_hz[mavlink.MAV_DATA_STREAM_POSITION] >= 3
    wait_for(lambda: gov.plan.rates_hz == full, 90.0, "the full rates back")
    wait_for(lambda: rate_hz(client, "ATTITUDE", 3.0) > before * 0.7, 30.0, "ATTITUDE at its full rate again")


def test_a_boat_sending_faster_than_asked_is_asked_for_less_until_it_fits():
    """A simulator at 5x sends its streams in simulated time, five times what the plan costs: measured against what
    arrives, the plan comes down to the floors, and the frames the radio's full buffer was dropping come through."""
    port = free_udp_port()
    with start_sim([f"udpin:127.0.0.1:{port},{RADIO}"], speedup=5.0, home=HOME):
        fleet = Fleet([f"udpout:127.0.0.1:{port}"])
        try:
            conn = fleet.connections[0]
            gov, monitor = fleet.stream_governors[conn], fleet.link_monitors[conn]
            wait_for(lambda: (monitor.quality(1).loss_percent or 0.0) > 25.0, 30.0, "the radio overrun")
            wait_for(lambda: gov.excess > 2.0 and gov.plan.rates_hz[mavlink.MAV_DATA_STREAM_EXTRA1] == 1, 60.0,
                     "the plan at its floors")  # fmt: skip
            assert gov.plan.rates_hz[mavlink.MAV_DATA_STREAM_POSITION] == 3
            wait_for(lambda: (monitor.quality(1).loss_percent or 100.0) < 15.0, 60.0, "the loss back to the radio's")
            # what arrives is measured over a sliding window: it comes under the link's budget a little after the loss
            wait_for(lambda: monitor.rx_bytes_s() < 57600 / 10 * 0.7, 30.0, "what arrives within 70 % of the link")
        finally:
            fleet.close()
