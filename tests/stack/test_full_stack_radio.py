"""The whole stack with the shore link on the simulator's SiK radio model (57.6 kbit/s serial, 252-byte packets,
2 KB buffer, 120 ms more each way, 10 % packet loss in bursts; the companion on its own wire): a mission uploads
and verifies through the shore app, the companion flies it, the shore app shows the link's figures and gets the
boat's position at 2 Hz or more, and an emergency stop is confirmed by the flight controller's HEARTBEAT within
3 s while telemetry streams. At 3x: the radio carries wall-clock bytes and a simulator at 3x sends its streams
three times as often (the shore app's stream governor measures that and asks for less)."""

from __future__ import annotations

import time

from tests.stack.full_stack import HOME, Observer, Shore, deploy_config, first_run_token, running, square
from usvcore.geo import LocalFrame

RADIO = 'sim.shore_radio="sik:latency_ms=120,loss=0.1,burst=3,seed=4"'
SPEEDUP = 3.0
#: the deployment's own FS_TIMEOUT (the other system tests use 2 s): a lossy radio loses two 1 Hz heartbeats in a
#: row often enough to set off a 2 s failsafe, which a real deployment on a radio must not
FS_TIMEOUT = "sim.params.FS_TIMEOUT=5"
FRAME = LocalFrame(*HOME)
SQUARE = square(FRAME, 40.0, legs=4, start_m=(10.0, 0.0))


def test_a_mission_over_the_radio_with_link_figures_position_rate_and_a_confirmed_stop(tmp_path):
    config = deploy_config(tmp_path, RADIO, FS_TIMEOUT, speedup=SPEEDUP)
    output: list[str] = []
    with running(config, echo=output.append):
        observer = Observer(config.vehicle.shore, config.signing_key_path)  # behind the same radio as the app
        shore = Shore(config.shore_url)
        try:
            shore.setup_admin(first_run_token("\n".join(output)))
            # the mission read on connect crosses the radio too: an upload waits for it (409 "already running")
            shore.wait_vehicle(lambda v: v["lat_deg"] is not None and v["link"]["txbuf"] is not None
                               and v["mission_held"]["read_at"] is not None and not v["mission_busy"], 120.0,
                               "the boat, its radio's status and its mission read")  # fmt: skip
            uploaded = time.monotonic()
            shore.save_and_upload("radio square", SQUARE)
            upload_s = time.monotonic() - uploaded
            shore.engage("GUIDED")
            shore.wait_vehicle(lambda v: (v["mission_seq"] or 0) >= 3 and (v["speed_m_s"] or 0) > 1.0, 120.0,
                               "underway to item 3")  # fmt: skip
            link = shore.vehicle()["link"]
            assert link["loss_percent"] is not None and link["latency_ms"] >= 240.0, link
            assert link["rssi"] is not None and link["remrssi"] is not None, link
            counted_from = time.monotonic()
            before = len(observer.snapshot()["track"])
            while time.monotonic() - counted_from < 5.0:  # counting positions over a span (a rate)
                time.sleep(0.5)
            rate = (len(observer.snapshot()["track"]) - before) / (time.monotonic() - counted_from)
            assert rate >= 2.0, f"position at {rate:.1f} Hz over the radio"

            pressed = time.monotonic()
            stop = shore.post("/api/vehicles/1/estop")
            assert stop["acked"], stop
            seen = observer.wait(lambda s: any(at > pressed and not armed for at, _m, armed in s["modes"]), 10.0,
                                 "a disarmed HEARTBEAT")  # fmt: skip
            disarmed_at = next(at for at, _mode, armed in seen["modes"] if at > pressed and not armed)
            assert disarmed_at - pressed <= 3.0, f"the stop took {disarmed_at - pressed:.1f} s to show disarmed"
            state = shore.wait_vehicle(lambda v: v["estop"] and v["estop"]["done"], 30.0, "the stop done")
            assert state["estop"]["disarm_confirmed"] and state["armed"] is False
            print(f"\nover the radio: upload {upload_s:.1f} s (5 items + home, verified), loss "
                  f"{link['loss_percent']} %, round trip {link['latency_ms']} ms, position {rate:.1f} Hz, stop "
                  f"{disarmed_at - pressed:.2f} s")
        finally:
            shore.close()
            observer.close()
