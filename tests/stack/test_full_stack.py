"""The whole system as real processes on 127.0.0.1: the simulator (3-DOF boat, 0.2 m/s cross current, waves, 10x),
the MPC companion (yaw-rate back-end) and the shore app, started by the launcher's own parts table and supervisor.
The shore app is driven over HTTP as its page drives it; an independent MAVLink observer on the FC's shore address
checks what the boat did."""

from __future__ import annotations

import contextlib
import math
import re
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import pytest

from sim.process import wait_until
from stack.config import DeployConfig
from stack.supervisor import Stack
from tests.stack.full_stack import (
    HOME,
    Observer,
    Shore,
    deploy_config,
    first_run_token,
    leg_errors,
    mean_speed,
    running,
    square,
)
from usvcore.geo import LocalFrame

FRAME = LocalFrame(*HOME)
#: a 4-leg square of 60 m sides starting 10 m north of home: about 250 m, 170 s at cruise speed
SQUARE = square(FRAME, 60.0, legs=4, start_m=(10.0, 0.0))
#: the tracking test's speed-up: at 10x on a loaded 2-core machine the companion's 12.5 Hz loop (125 Hz wall) is
#: starved often enough to double its error; 5x keeps the figures those of the controller, not of the scheduler
TRACKING_SPEEDUP = 5.0
#: the turn onto a leg and the settling after it, left out of the straight-leg figures (m along the leg)
SETTLE_M = 20.0
#: straight-leg bounds after settling, every leg, on the simulator's true position (measured 0.05-0.12 m RMS,
#: 0.08-0.19 m max per leg on a loaded machine; the bounds leave room for a starved scheduler)
MAX_LEG_RMS_M, MAX_LEG_ABS_M = 0.4, 1.0
HOLD, GUIDED = 4, 15  # Rover custom modes
#: a boat that has stopped: mean speed over ground over the last wall second (10 s simulated), m/s; the current
#: and the waves alone drift it at 0.2-0.4, the cruise speed is 1.55
STOPPED_M_S = 0.5


def stopped(snapshot: dict[str, list]) -> bool:
    speed = mean_speed(snapshot, time.monotonic() - 1.0)
    return speed is not None and speed < STOPPED_M_S


@dataclass
class Running:
    config: DeployConfig
    stack: Stack
    shore: Shore
    observer: Observer
    output: list[str]


@contextlib.contextmanager
def started(state_dir: Path, overrides: Sequence[str] = ()) -> Iterator[Running]:
    """The stack running, its shore app set up with an admin, an observer listening."""
    config = deploy_config(state_dir, *overrides)
    output: list[str] = []
    with running(config, echo=output.append) as stack:
        observer = Observer(config.vehicle.shore, config.signing_key_path)
        shore = Shore(config.shore_url)
        try:
            shore.setup_admin(first_run_token("\n".join(output)))
            yield Running(config, stack, shore, observer, output)
        finally:
            shore.close()
            observer.close()


@pytest.fixture
def system(tmp_path, request) -> Iterator[Running]:
    """A stack of its own for the test; ``indirect`` parametrisation gives extra deployment overrides."""
    with started(tmp_path, getattr(request, "param", ())) as up:
        yield up


@pytest.fixture(scope="module")
def _shared_stack(tmp_path_factory) -> Iterator[Running]:
    """Runs from the first test that takes it to the end of the module: the tests with a stack of their own come
    before those (a stack left running beside another one only takes its CPU)."""
    with started(tmp_path_factory.mktemp("shared")) as up:
        yield up


@pytest.fixture
def shared(_shared_stack) -> Iterator[Running]:
    """The module's stack at the default speed-up, shared by the tests that stop the boat or kill a part (a stack
    start is most of such a test's time), handed over as a test needs it: every part running (a killed one started
    again), the boat disarmed, the companion heard and disengaged, and an observer of its own that has heard nothing
    of the tests before. The boat is wherever the last test left it: each flies the square from there."""
    up = _shared_stack
    if up.stack.part("shore").poll() is not None:
        up.stack.restart("shore", timeout_s=120.0)
        up.shore.login()
    if up.shore.vehicle()["armed"]:
        up.shore.command("disarm")
    if up.stack.part("companion").poll() is not None:
        up.stack.restart("companion", timeout_s=120.0)
    assert up.stack.exited() is None, up.stack.exited()
    up.shore.wait_vehicle(lambda v: v["link"]["state"] == "connected" and v["armed"] is False and
                          v["companion"]["present"] and not v["companion"]["engaged"], 60.0,
                          "the shared stack ready for the next test")  # fmt: skip
    observer = Observer(up.config.vehicle.shore, up.config.signing_key_path)
    try:
        yield replace(up, observer=observer)
    finally:
        observer.close()


def fly(system: Running, document: dict, name: str = "square") -> int:
    mission_id = system.shore.save_and_upload(name, document)
    system.shore.engage("MANUAL" if system.config.companion.backend == "steering" else "GUIDED")
    return mission_id


def underway(system: Running, item: int, timeout_s: float = 60.0) -> None:
    """Wait until the companion has the boat heading for mission item ``item`` at speed."""
    system.shore.wait_vehicle(lambda v: (v["mission_seq"] or 0) >= item and (v["speed_m_s"] or 0) > 1.0, timeout_s,
                              f"underway to item {item}")  # fmt: skip


@pytest.mark.parametrize("system", [[f"sim.speedup={TRACKING_SPEEDUP}", "sim.truth_hz=10"]], indirect=True)
def test_a_mission_uploaded_through_the_shore_app_is_flown_to_the_end_by_the_companion(system):
    fly(system, SQUARE)
    end = system.shore.wait_vehicle(lambda v: not v["companion"]["engaged"], 180.0, "mission flown to its end")
    assert end["companion"]["last_text"] == "companion: disengaged: mission complete, HOLD"
    assert end["mode"] == "HOLD" and end["mission_seq"] == len(SQUARE["waypoints"])
    seen = system.observer.snapshot()
    errors = leg_errors(seen["truth"], SQUARE, FRAME, SETTLE_M)
    assert sorted(errors) == [2, 3, 4, 5], errors.keys()  # every leg of the square was flown and measured
    print(f"\nstraight legs after {SETTLE_M:g} m (true position), 3-DOF boat, 0.2 m/s cross current, 0.3 m waves, "
          f"3 m/s wind with gusts, white GNSS noise, {TRACKING_SPEEDUP:g}x")
    print("| leg to item | samples | RMS (m) | max (m) |\n| --- | --- | --- | --- |")
    for item, values in sorted(errors.items()):
        rms = math.sqrt(sum(e * e for e in values) / len(values))
        print(f"| {item} | {len(values)} | {rms:.2f} | {max(map(abs, values)):.2f} |")
        assert len(values) >= 20 and rms <= MAX_LEG_RMS_M and max(map(abs, values)) <= MAX_LEG_ABS_M, (
            f"leg to item {item}: RMS {rms:.2f} m, max {max(map(abs, values)):.2f} m over {len(values)} samples")
    assert any(active for _at, active in seen["companion_active"])  # it was the companion that steered
    assert len(seen["xte"]) > 20  # and it told the shore its cross-track error all along


@pytest.mark.parametrize("system", [["companion.backend=steering"]], indirect=True)
def test_killing_the_shore_app_with_the_steering_backend_the_failsafe_still_sees_it(system):
    """MANUAL + RC override under the GCS id (docs/design/ardupilot.md#the-shore-link-trap): the companion watches the
    shore app's HEARTBEAT
    itself and lets go when it stops, so its overrides do not hide the dead link: the FC's GCS failsafe holds the
    boat as set, and the boat stops."""
    fly(system, SQUARE)
    underway(system, 3)
    system.stack.part("shore").kill()
    fs = system.config.sim.params
    system.observer.wait(lambda s: any(t.startswith("Failsafe: GCS heartbeat lost") for t in s["texts"]), 30.0,
                         "GCS failsafe in MANUAL")  # fmt: skip
    system.observer.wait(lambda s: s["modes"] and s["modes"][-1][1] == HOLD, 10.0, "HOLD (FS_ACTION 2)")
    system.observer.wait(lambda s: not s["companion_active"][-1][1], 15.0, "companion disengaged")
    seen = system.observer.wait(stopped, 60.0, "the boat stopped")
    assert fs["FS_ACTION"] == 2 and seen["modes"][-1][1:] == (HOLD, True)


def test_emergency_stop_through_the_shore_app_mid_mission_disarms_and_stops_the_boat(shared):
    system = shared
    assert system.shore.vehicle()["estop"] is None  # the first stop of the shared stack: the report below is this one's
    fly(system, SQUARE)
    underway(system, 3)
    pressed = time.monotonic()
    stop = system.shore.post("/api/vehicles/1/estop")
    assert stop["acked"], stop
    state = system.shore.wait_vehicle(lambda v: v["armed"] is False and v["estop"] and v["estop"]["done"], 30.0,
                                      "disarmed after the stop")  # fmt: skip
    assert state["estop"]["disarm_confirmed"] and state["estop"]["ok"], state["estop"]
    assert state["mode"] == "HOLD"
    system.shore.wait_vehicle(lambda v: not v["companion"]["engaged"], 15.0, "companion disengaged")
    before = mean_speed(system.observer.snapshot(), pressed - 1.0, pressed)
    assert before is not None and before > 1.0  # it was going at cruise speed
    system.observer.wait(stopped, 30.0, "the boat stopped")
    log = system.shore.get("/api/commands")
    assert any(entry["command"] == "estop" and entry["ok"] for entry in log), log


def test_killing_the_companion_mid_mission_the_flight_controller_stops_the_boat(shared):
    system = shared
    fly(system, SQUARE)
    underway(system, 3)
    system.stack.part("companion").kill()
    system.observer.wait(lambda s: "target not received last 3secs, stopping" in s["texts"], 30.0,
                         "the FC's GUIDED target timeout (Rover's own words)")  # fmt: skip
    seen = system.observer.wait(stopped, 60.0, "the boat stopped")
    assert seen["modes"][-1][1] == GUIDED and seen["modes"][-1][2]  # held in GUIDED, still armed: no one disarmed it
    state = system.shore.wait_vehicle(lambda v: not v["companion"]["present"], 30.0, "companion shown absent")
    assert state["armed"] is True and state["mode"] == "GUIDED"


def test_killing_the_shore_app_the_boat_fails_safe_and_a_restart_keeps_missions_and_log(shared):
    system = shared
    mission_id = fly(system, SQUARE)
    underway(system, 3)
    missions_before = system.shore.get("/api/missions")
    log_before = system.shore.get("/api/commands")
    assert {"set_mode", "arm", "companion_start"} <= {e["command"] for e in log_before}
    system.stack.part("shore").kill()
    killed = time.monotonic()
    fs = system.config.sim.params
    assert fs["FS_GCS_ENABLE"] == 1 and fs["FS_ACTION"] == 2  # the deployment's failsafe: Hold
    seen = system.observer.wait(lambda s: any(t.startswith("Failsafe: GCS heartbeat lost") for t in s["texts"]),
                                30.0, "GCS failsafe")  # fmt: skip
    said = next(t for t in seen["texts"] if t.startswith("Failsafe: GCS heartbeat lost"))
    silent = re.match(r"Failsafe: GCS heartbeat lost for ([\d.]+) s", said)
    assert silent and float(silent[1]) >= fs["FS_TIMEOUT"], said  # the shore app's silence, nothing else, set it off
    seen = system.observer.wait(lambda s: s["modes"] and s["modes"][-1][1] == HOLD, 10.0, "HOLD")
    held_at = next(at for at, mode, _armed in seen["modes"] if at > killed and mode == HOLD)
    # not masked: no companion traffic fed the FC's GCS timer (one heartbeat period + the timeout + slack)
    assert held_at - killed <= fs["FS_TIMEOUT"] + 1.0 + 2.0
    system.observer.wait(lambda s: not s["companion_active"][-1][1], 15.0, "companion disengaged on the mode change")
    system.stack.restart("shore", timeout_s=120.0)
    system.shore.login()
    assert system.shore.get("/api/missions") == missions_before
    assert system.shore.get(f"/api/missions/{mission_id}")["document"]["waypoints"] == SQUARE["waypoints"]
    log_after = system.shore.get("/api/commands")
    assert log_after[-len(log_before):] == log_before  # every entry as it was, newest first
    state = system.shore.wait_vehicle(lambda v: v["link"]["state"] == "connected" and v["mode"] == "HOLD", 30.0,
                                      "the restarted app sees the boat")  # fmt: skip
    assert wait_until(lambda: system.shore.vehicle()["companion"]["present"], 15.0)
    assert state["armed"] is True
