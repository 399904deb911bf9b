"""The whole stack for the system tests: the launcher's own parts table and supervisor (``stack.parts``,
``stack.supervisor``) on free loopback ports, the shore app driven over HTTP as its page drives it (first-run
setup, session cookie, CSRF header), and an independent MAVLink observer of the flight controller."""

from __future__ import annotations

import contextlib
import math
import re
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import httpx

from benchmarks.companion_flights import RATIO_SEA
from gcs.connection import Connection
from sim.process import wait_until
from stack.config import DeployConfig, load_config
from stack.parts import PROBE_SYSTEM_ID, plan
from stack.signing import prepare as prepare_signing
from stack.supervisor import Stack
from tests.stack.launcher import free_ports_overrides
from usvcore.geo import LocalFrame
from usvcore.signing import load_signing_key

#: the simulator's default home (sim/default.toml); missions are laid out around it
HOME = (45.7745, 126.678)
#: the sea of the must-hold tests: the companion issue's ratio sea (0.2 m/s cross current, 0.3 m waves, the default
#: wind and gusts, the white part of the ordinary-GNSS sensors; benchmarks/companion_flights.py), so the straight-leg
#: bounds are measured as there, on the simulator's true position
SEA = [f"sim.settings.{item}" for item in RATIO_SEA if not item.startswith("vessel.model")]
ADMIN, PASSWORD = "skipper", "correct horse battery"



#: the companion's stale-telemetry guard (0.5 s wall by default) trips on a 2-core CI machine running eight test
#: jobs, where a process can wait that long for a core; the tests are about the stack, not the scheduler
CI_STALE_S = "companion.settings.timeouts.telemetry_stale_s=2.0"


def deploy_config(state_dir: Path, *overrides: str, speedup: float = 10.0) -> DeployConfig:
    return load_config(overrides=[*free_ports_overrides(state_dir), f"sim.speedup={speedup}", "sim.seed=3", *SEA,
                                  "sim.params.FS_TIMEOUT=2", CI_STALE_S, *overrides])  # fmt: skip


@contextlib.contextmanager
def running(config: DeployConfig, group: str = "up", echo: Callable[[str], None] | None = None) -> Iterator[Stack]:
    """The stack as ``python -m stack`` starts it: the signing key made (or read) first, then the parts."""
    lines: list[str] = []
    prepare_signing(config)
    stack = Stack(echo or lines.append)
    with stack:
        stack.start(plan(config, group), timeout_s=120.0)
        yield stack


def first_run_token(output: str) -> str:
    found = re.search(r"First-run token \(shown once\): (\S+)", output)
    assert found, f"the shore app printed no first-run token:\n{output}"
    return found[1]


def square(frame: LocalFrame, side_m: float, legs: int = 4, start_m: tuple[float, float] = (0.0, 0.0),
           speed_m_s: float | None = None) -> dict[str, Any]:  # fmt: skip
    """A mission document (the shore app's editor format): ``legs`` legs around a square of ``side_m``."""
    corners = [(side_m, 0.0), (side_m, side_m), (0.0, side_m), (0.0, 0.0)]  # north first: the way the boat faces
    points = [start_m] + [(start_m[0] + n, start_m[1] + e) for n, e in (corners * 3)[:legs]]
    waypoints = []
    for north, east in points:
        lat, lon = frame.to_wgs84(north, east)
        waypoints.append({"lat": lat, "lon": lon, "speed_m_s": speed_m_s})
    lat, lon = frame.to_wgs84(*start_m)
    return {"home": {"lat": lat, "lon": lon}, "waypoints": waypoints}


class Shore:
    """The shore app's HTTP API as its page uses it."""

    def __init__(self, base_url: str) -> None:
        self.http = httpx.Client(base_url=base_url, timeout=30.0)
        self.csrf: str | None = None

    def close(self) -> None:
        self.http.close()

    def _headers(self) -> dict[str, str]:
        return {"X-CSRF-Token": self.csrf} if self.csrf else {}

    def get(self, path: str, **kwargs: Any) -> Any:
        response = self.http.get(path, **kwargs)
        assert response.status_code == 200, f"GET {path}: {response.status_code} {response.text}"
        return response.json()

    def post(self, path: str, json: Any = None, expect: tuple[int, ...] = (200, 201, 202)) -> Any:
        response = self.http.post(path, json=json, headers=self._headers())
        assert response.status_code in expect, f"POST {path}: {response.status_code} {response.text}"
        return response.json() if response.content else None

    def setup_admin(self, token: str) -> None:
        me = self.post("/api/auth/setup", {"token": token, "username": ADMIN, "password": PASSWORD})
        self.csrf = me["csrf_token"]

    def login(self) -> None:
        me = self.post("/api/auth/login", {"username": ADMIN, "password": PASSWORD})
        self.csrf = me["csrf_token"]

    def vehicle(self, system_id: int = 1) -> dict[str, Any]:
        return self.get(f"/api/vehicles/{system_id}")

    def wait_vehicle(self, predicate: Callable[[dict[str, Any]], bool], timeout_s: float, what: str) -> dict:
        seen: list[dict] = []

        def check() -> bool:
            response = self.http.get("/api/vehicles/1")
            if response.status_code != 200:
                return False
            seen.append(response.json())
            return predicate(seen[-1])

        assert wait_until(check, timeout_s, 0.2), f"{what}: not within {timeout_s:g} s; last state {seen[-1:]}"
        return seen[-1]

    def command(self, name: str, body: Any = None) -> dict[str, Any]:
        return self.post(f"/api/vehicles/1/commands/{name}", body)

    def save_and_upload(self, name: str, document: dict[str, Any]) -> int:
        mission = self.post("/api/missions", {"name": name, "document": document})
        self.post("/api/vehicles/1/upload", {"mission_id": mission["id"]})
        done = wait_until(lambda: self.get("/api/vehicles/1/upload")["state"] != "running", 60.0, 0.2)
        job = self.get("/api/vehicles/1/upload")
        assert done and job["state"] == "done" and job["verified"], job
        return mission["id"]

    def engage(self, mode: str = "GUIDED") -> None:
        """As an operator does: the back-end's mode (GUIDED for yaw-rate, MANUAL for steering), arm, then start
        the companion (MISSION_START to component 191)."""
        self.wait_vehicle(lambda v: v["companion"]["present"] and v["lat_deg"] is not None, 60.0,
                          "companion heard and position known")  # fmt: skip
        self.command("set_mode", {"mode": mode})
        self.command("arm")
        self.command("companion_start")
        self.wait_vehicle(lambda v: v["companion"]["engaged"], 30.0, "companion engaged")


class Observer:
    """An independent MAVLink listener on the FC's shore address (system PROBE_SYSTEM_ID: feeds no failsafe),
    signing with the deployment's key when it has one (``key_file``)."""

    def __init__(self, url: str, key_file: Path | None = None) -> None:
        key = None if key_file is None else load_signing_key(key_file)
        self.conn = Connection(url, source_system=PROBE_SYSTEM_ID, signing_key=key)
        self._lock = threading.Lock()
        self.modes: list[tuple[float, int, bool]] = []  # (wall, custom_mode, armed)
        self.texts: list[str] = []
        self.speeds: list[tuple[float, float]] = []  # (wall, ground speed m/s)
        self.xte: list[tuple[float, float]] = []  # companion's xte_m (wall, m)
        self.companion_active: list[tuple[float, bool]] = []
        self.track: list[tuple[float, float, float, int]] = []  # (wall, lat, lon, current mission item)
        #: the simulator's true position (sim.truth_hz): (wall, north m, east m from home, current mission item)
        self.truth: list[tuple[float, float, float, int]] = []
        self._current = -1
        self._truth_north: float | None = None
        self.conn.subscribe(self._on, types=["HEARTBEAT", "STATUSTEXT", "GLOBAL_POSITION_INT", "NAMED_VALUE_FLOAT",
                                             "MISSION_CURRENT"])  # fmt: skip

    def _on(self, msg: Any) -> None:
        now = time.monotonic()
        kind = msg.get_type()
        with self._lock:
            if kind == "HEARTBEAT" and msg.get_srcComponent() == 1:
                self.modes.append((now, msg.custom_mode, bool(msg.base_mode & 128)))
            elif kind == "HEARTBEAT" and msg.get_srcComponent() == 191:
                self.companion_active.append((now, msg.system_status == 4))
            elif kind == "STATUSTEXT":
                text = msg.text if isinstance(msg.text, str) else msg.text.decode(errors="replace")
                self.texts.append(text.rstrip("\x00"))
            elif kind == "GLOBAL_POSITION_INT":
                self.speeds.append((now, math.hypot(msg.vx, msg.vy) / 100.0))
                self.track.append((now, msg.lat / 1e7, msg.lon / 1e7, self._current))
            elif kind == "MISSION_CURRENT":
                self._current = msg.seq
            elif kind == "NAMED_VALUE_FLOAT":
                name = (msg.name if isinstance(msg.name, str) else msg.name.decode(errors="replace")).rstrip("\x00")
                if msg.get_srcComponent() == 191 and name == "xte_m":
                    self.xte.append((now, msg.value))
                elif msg.get_srcComponent() == 1 and name == "SIM_N":
                    self._truth_north = msg.value
                elif msg.get_srcComponent() == 1 and name == "SIM_E" and self._truth_north is not None:
                    self.truth.append((now, self._truth_north, msg.value, self._current))

    def snapshot(self) -> dict[str, list]:
        with self._lock:
            return {"modes": list(self.modes), "texts": list(self.texts), "speeds": list(self.speeds),
                    "xte": list(self.xte), "companion_active": list(self.companion_active),
                    "track": list(self.track), "truth": list(self.truth)}  # fmt: skip

    def wait(self, predicate: Callable[[dict[str, list]], bool], timeout_s: float, what: str) -> dict[str, list]:
        assert wait_until(lambda: predicate(self.snapshot()), timeout_s, 0.1), (
            f"{what}: not within {timeout_s:g} s; last modes {self.snapshot()['modes'][-3:]}, "
            f"texts {self.snapshot()['texts'][-8:]}")
        return self.snapshot()

    def close(self) -> None:
        self.conn.close()


def leg_errors(truth: list[tuple[float, float, float, int]], document: dict[str, Any], frame: LocalFrame,
               settle_m: float) -> dict[int, list[float]]:
    """Cross-track errors (m, + = right) of the boat's true track (``Observer.truth``: north, east from home) on
    each straight leg of ``document`` (no speed items: mission item k is waypoint k - 1), leaving out the first
    ``settle_m`` of each leg (the turn onto it) and the approach to the first waypoint. Independent of the
    companion and of the GNSS noise: the simulator's true position against the geometry."""
    points = [frame.to_ne(wp["lat"], wp["lon"]) for wp in document["waypoints"]]
    errors: dict[int, list[float]] = {}
    for _at, north, east, item in truth:
        if not 2 <= item <= len(points):
            continue
        (n0, e0), (n1, e1) = points[item - 2], points[item - 1]
        length = math.hypot(n1 - n0, e1 - e0)
        along = ((north - n0) * (n1 - n0) + (east - e0) * (e1 - e0)) / length
        if settle_m <= along <= length:
            errors.setdefault(item, []).append(((east - e0) * (n1 - n0) - (north - n0) * (e1 - e0)) / length)
    return errors


def mean_speed(snapshot: dict[str, list], since_wall: float, until_wall: float = math.inf) -> float | None:
    """The mean ground speed (m/s) the FC reported between two time.monotonic() instants, None if too few."""
    speeds = [speed for at, speed in snapshot["speeds"] if since_wall <= at <= until_wall]
    return sum(speeds) / len(speeds) if len(speeds) >= 3 else None


__all__ = ["ADMIN", "HOME", "Observer", "leg_errors", "PASSWORD", "SEA", "Shore",
           "deploy_config", "first_run_token", "running", "mean_speed", "square"]  # fmt: skip
