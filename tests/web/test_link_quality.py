"""The crew's link figures through the real simulator behind its SiK radio model (sim.radio_model: 57.6 kbit/s
serial, 252-byte packets, 2 KB buffer, 120 ms more each way, packet loss in bursts): the app's loss figure (from
MAVLink sequence numbers) is within 10 points of the loss the radio really caused (the simulator prints it on exit),
its round trip (TIMESYNC) covers the two 120 ms legs, the radio's RADIO_STATUS figures are shown, and the live
WebSocket carries the same ``link`` object with history columns for the plot."""

from __future__ import annotations

import re
import statistics
import time
from contextlib import ExitStack
from pathlib import Path

from fastapi.testclient import TestClient

from sim.process import SimProcess, free_udp_port, start_sim
from tests.web.conftest import log_in, make_client
from tests.web.shore import wait_for

HOME = (45.7745, 126.678)
LATENCY_MS = 120
LOSSES = (0.15, 0.3)


def true_down_loss(stdout: str) -> float:
    """The share of frames the radio lost boat -> shore, from the simulator's exit line."""
    found = re.search(r"radio on link 0: .*down frames=(\d+) lost=(\d+)", stdout)
    assert found, f"no radio line in the simulator's output:\n{stdout}"
    frames, lost = int(found[1]), int(found[2])
    # a loaded machine's simulator sends fewer in the same time: 500 frames in bursts of 3 still put the true loss
    # within about 4 points (one standard deviation), well inside the 10 the figure is allowed
    assert frames > 500, f"too few frames to judge a loss figure: {found[0]}"
    return 100.0 * lost / frames


def link(client: TestClient) -> dict:
    r = client.get("/api/vehicles/1")
    return r.json()["link"] if r.status_code == 200 else {}


def open_rig(loss: float, db: Path) -> tuple[ExitStack, SimProcess, TestClient]:
    """A simulator behind a radio losing ``loss`` and an app on it, logged in; the stack closes them."""
    with ExitStack() as stack:
        port = free_udp_port()
        radio = f"radio=sik:latency_ms={LATENCY_MS},loss={loss},burst=3,seed=7"
        sim = stack.enter_context(start_sim([f"udpin:127.0.0.1:{port},{radio}"], home=HOME))
        client = stack.enter_context(make_client(db, [f"udpout:127.0.0.1:{port}"]))
        log_in(client)
        return stack.pop_all(), sim, client


def check_first_figures(client: TestClient) -> dict:
    """The figures as they first come: the link's state, the radio's status, the round trip."""
    first = link(client)
    assert first["state"] in ("connected", "regained")
    assert first["rssi"] is not None and first["remrssi"] is not None and first["txbuf"] is not None
    assert first["latency_ms"] >= 2 * LATENCY_MS  # TIMESYNC crosses the radio twice
    return first


def check_live(client: TestClient) -> None:
    """The live WebSocket carries the same ``link`` object, and history columns for the plot."""
    with client.websocket_connect("/api/live") as ws:
        hello = ws.receive_json()
        live = hello["vehicles"][0]["link"]
        assert set(live) >= {"state", "loss_percent", "latency_ms", "rssi", "remrssi", "txbuf"}
        assert hello["columns"][-5:] == ["loss_pct", "latency_ms", "rssi", "remrssi", "txbuf"]
        rows = hello["history"]["1"]
        assert any(row[-1] is not None for row in rows), "the plot history carries the radio's txbuf"


def test_the_pages_loss_figure_is_within_10_points_of_the_true_loss(tmp_path: Path):
    """Each loss in ``LOSSES`` on a radio of its own (its own simulator and app), measured over the same 20 s."""
    sims: dict[float, SimProcess] = {}
    firsts: dict[float, dict] = {}
    figures: dict[float, list[float]] = {loss: [] for loss in LOSSES}
    clients: dict[float, TestClient] = {}
    with ExitStack() as rigs:
        for loss in LOSSES:  # one after the other: the app's database migrations are not for two threads at once
            rig, sims[loss], clients[loss] = open_rig(loss, tmp_path / f"shore-{loss}.sqlite3")
            rigs.enter_context(rig)
        for loss, client in clients.items():
            wait_for(lambda c=client: link(c).get("loss_percent") is not None and link(c).get("latency_ms") is not None,
                     60.0, f"loss and round-trip figures at loss {loss}")  # fmt: skip
            firsts[loss] = check_first_figures(client)
        deadline = time.monotonic() + 20.0
        while time.monotonic() < deadline:  # the figures over 20 s (the app's window is 10 s)
            for loss, client in clients.items():
                figures[loss].append(link(client)["loss_percent"])
            time.sleep(1.0)
        for client in clients.values():
            check_live(client)
    for loss in LOSSES:
        true = true_down_loss(sims[loss].stdout)
        measured = statistics.mean(f for f in figures[loss] if f is not None)
        print(f"loss {loss}: the app said {measured:.1f} %, the radio lost {true:.1f} %, "
              f"rtt {firsts[loss]['latency_ms']} ms")  # fmt: skip
        assert abs(measured - true) <= 10.0, (
            f"loss {loss}: the app says {measured:.1f} % lost, the radio lost {true:.1f} %"
        )
        assert true > 5.0, f"loss {loss}: the radio lost only {true:.1f} %: this run does not test the figure"
