"""The boats the shore app drives: one ``gcs.Connection`` per ``--vehicle`` link, one ``BoatEntry`` per system id
heard on it (its ``gcs.Vehicle``, its stop thread, its companion's state, its upload job, its plot history).

Threads: MAVLink callbacks (receive thread) only store numbers and raise a flag; blocking work (commands, mission
transfers) runs in this module's own thread pool or upload threads, never on the event loop and never in the pool
the database calls use; the emergency stop has a thread per boat (``web.stop``).

What the live view shows beyond ``gcs.state.VehicleState``:

* the companion (component 191, the seam's contract): present while its HEARTBEAT is younger than
  ``companion_lost_after_s``; engaged when that HEARTBEAT's ``system_status`` is MAV_STATE_ACTIVE; back-end from
  ``custom_mode`` (1 steering, 2 yaw-rate); its NAMED_VALUE_FLOATs (``contract.TELEMETRY_NAMES``: the estimate's
  cross-track error ``xte_m`` and its 1-sigma ``xte_sd_m``, ``hdg_err_d``, ``yaw_dist``, ``drift_m_s``, ``cmd_d``,
  the station hold's) and its recent "companion: " STATUSTEXTs, chunks joined (a refusal's reason, the items it
  skipped). ``xte_sd_m`` is checked as it is read (``contract.xte_sd_m``): None for "none" and for a value that is
  no standard deviation, which is named in ``value_errors``;
* the fence as one state (``gcs.fence_status``: unknown / none / disabled / inside / breached, stale with its
  message), and a FENCE BREACHED alarm while a current one says so of a boat not known to be disarmed;
* the rudder as the flight controller drives it: SERVO_OUTPUT_RAW servo1 (Rover's steering output), as percent of
  full deflection, (pwm - 1500) / 400 * 100 (the simulator's and ArduPilot's default 1100..1900 us range).
"""

from __future__ import annotations

import contextlib
import functools
import threading
import time
from collections import deque
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.connection import Connection, LinkState, Message, VehicleLink
from gcs.errors import GcsError
from gcs.fence_status import FenceState, fence_view
from gcs.files.model import MissionPlan
from gcs.link_monitor import LinkMonitor
from gcs.mission_transfer import UploadReport
from gcs.plan_transfer import read_fence_and_rally, upload_plan
from gcs.statustext import StatusTextJoiner
from gcs.stream_rates import StreamGovernor
from gcs.vehicle import Vehicle
from usvcore import companion_contract as contract
from usvcore.fence import Fence, FenceError, RallyPoint
from usvcore.mission import MissionItem
from usvcore.rover_modes import RoverMode
from web.link_gap import GapWatch
from web.link_view import link_alarms, link_row, link_view
from web.stop import no_vehicle

if TYPE_CHECKING:
    from web.stop_supervisor import StopProcess

#: the flight-controller mode each companion back-end needs before it engages (usvcore.companion_contract)
BACKEND_FC_MODE = {backend: RoverMode[name] for backend, name in contract.BACKEND_FC_MODE.items()}
HISTORY_HZ = 5.0
#: the companion's values checked as they are read, beyond gcs.state's (finite): name -> check (ValueError: refused)
_CHECKED_VALUES: dict[str, Callable[[float], float | None]] = {contract.XTE_SD: contract.xte_sd_m}


def rudder_percent(pwm_us: int) -> float | None:
    """SERVO_OUTPUT_RAW servo1 as percent of full deflection; None for an output not set (0, 65535)."""
    if not 800 <= pwm_us <= 2200:
        return None
    return contract.pwm_to_stick(pwm_us) * 100.0


class VehicleNotFound(LookupError):
    """No boat with that system id has been heard."""


class Busy(RuntimeError):
    """The boat is already doing what was asked for (a mission transfer running)."""


@dataclass
class UploadJob:
    """A mission upload running (or done) in its own thread; ``sent``/``total`` are items acknowledged so far."""

    id: int
    system_id: int
    mission_id: int
    version: int
    username: str
    total: int
    items: list[MissionItem]
    sent: int = 0
    state: str = "running"  # running / done / failed
    error: str | None = None
    started_at: float = field(default_factory=time.time)
    finished_at: float | None = None
    report: UploadReport | None = None

    def to_dict(self) -> dict:
        return {
            "id": self.id, "system_id": self.system_id, "mission_id": self.mission_id, "version": self.version,
            "username": self.username, "total": self.total, "sent": self.sent, "state": self.state,
            "error": self.error, "started_at": self.started_at, "finished_at": self.finished_at,
            "verified": None if self.report is None else self.report.verified,
            "elapsed_s": None if self.report is None else self.report.elapsed_s,
        }  # fmt: skip


#: "companion: " STATUSTEXTs kept per boat (the page shows the newest few)
COMPANION_TEXTS_KEPT = 20


@dataclass(frozen=True)
class HeldMission:
    """The mission the boat holds, as last read from it (item 0 its home), with its geofence and rally points: on
    connect, after every verified upload and on each download asked for; ``error`` says why the last read of the
    mission failed (the items are then the older ones), ``fence_error`` why the fence and rally points could not be
    read (``fence`` / ``rally`` are then the older ones, None when never read)."""

    revision: int
    items: tuple[MissionItem, ...] | None
    read_at: float | None  # wall time of the read the items come from
    why: str  # what the read followed: "connect", "upload 3 verified", "download"
    error: str | None = None
    error_at: float | None = None
    fence: Fence | None = None
    rally: tuple[RallyPoint, ...] | None = None
    fence_error: str | None = None

    def summary(self) -> dict[str, Any]:
        """For the live view: small (the waypoints and shapes come from ``GET .../mission/held``)."""
        fence = self.fence
        return {"revision": self.revision, "items": None if self.items is None else len(self.items),
                "read_at": self.read_at, "why": self.why, "error": self.error, "error_at": self.error_at,
                "fence_shapes": None if fence is None else len(fence.polygons) + len(fence.circles),
                "rally_points": None if self.rally is None else len(self.rally), "fence_error": self.fence_error}


@dataclass
class CompanionStatus:
    last_heartbeat_mono: float | None = None
    system_status: int | None = None
    custom_mode: int | None = None
    last_text: str | None = None
    last_text_at: float | None = None
    texts: deque[tuple[float, str]] = field(default_factory=lambda: deque(maxlen=COMPANION_TEXTS_KEPT))


class BoatEntry:
    """One boat: its Vehicle, companion state, rudder, upload job, history; ``stop`` is attached by the app."""

    def __init__(self, conn: Connection, system_id: int, fleet: Fleet) -> None:
        self.conn = conn
        self.system_id = system_id
        self.fleet = fleet
        self.link_monitor = fleet.link_monitors[conn]
        # mission and parameter transfers fit their timeouts to the link's measured round trip
        self.vehicle = Vehicle(conn, system_id, link_rtt_s=lambda: self.link_monitor.round_trip_s(system_id))
        self.gaps = GapWatch(conn, system_id, fleet.notify)  # what happened while the link was down
        self.companion = CompanionStatus()
        self.rudder_pct: float | None = None
        self.rudder_at: float | None = None
        self.last_rx_wall: float | None = None
        #: the flight controller's last HEARTBEAT carried a signature that checked out with our key
        self.fc_signed: bool | None = None
        self.upload: UploadJob | None = None
        self.history: deque[list[float | None]] = deque(maxlen=max(10, int(fleet.history_s * HISTORY_HZ)))
        self._last_sample = 0.0
        self.stop: Any = None  # web.stop.StopWorker, attached by the app
        self._joiner = StatusTextJoiner()
        self.held = HeldMission(0, None, None, "not read yet")
        self._held_lock = threading.Lock()
        self._text_lock = threading.Condition()
        self._unsubscribe = conn.subscribe(self._on_message)

    def close(self) -> None:
        self._unsubscribe()
        self.gaps.close()
        if self.stop is not None:
            self.stop.close()
        self.vehicle.close()

    def _on_message(self, msg: Message) -> None:  # receive thread: quick
        if msg.get_srcSystem() != self.system_id:
            return
        kind = msg.get_type()
        component = msg.get_srcComponent()
        if component == contract.COMPONENT_ID:
            if kind == "HEARTBEAT":
                self.companion.last_heartbeat_mono = time.monotonic()
                self.companion.system_status = int(msg.system_status)
                self.companion.custom_mode = int(msg.custom_mode)
            elif kind == "STATUSTEXT":
                text = self._joiner.feed(msg)  # a long refusal comes in 50-character chunks
                if text is not None and text.startswith("companion:"):
                    with self._text_lock:
                        self.companion.last_text, self.companion.last_text_at = text, time.time()
                        self.companion.texts.append((self.companion.last_text_at, text))
                        self._text_lock.notify_all()
        elif kind == "HEARTBEAT" and component == mavlink.MAV_COMP_ID_AUTOPILOT1:
            self.fc_signed = msg.get_signed()  # pymavlink sets it only for a signature checked with our key
        elif kind == "SERVO_OUTPUT_RAW":
            rudder = rudder_percent(int(msg.servo1_raw))
            if rudder is not None:
                self.rudder_pct, self.rudder_at = rudder, time.monotonic()
        self.last_rx_wall = time.time()
        self.fleet.notify()

    def read_mission(self, why: str) -> list[MissionItem]:
        """Download what the boat holds, its mission, then its fence and rally points (blocking: a worker thread),
        and keep them as ``held`` in one step once all are read. A failure of the mission is kept as the held copy's
        ``error`` (the older items stay, marked by their time) and raised; one of the fence or rally list as its
        ``fence_error`` (the older shapes stay) and not raised: the mission itself was read."""
        try:
            items = self.vehicle.missions.download()
        except Exception as exc:
            with self._held_lock:
                self.held = replace(self.held, revision=self.held.revision + 1, error=f"{why}: {exc}",
                                    error_at=time.time())  # fmt: skip
            self.fleet.notify()
            raise
        fence: Fence | None
        rally: tuple[RallyPoint, ...] | None
        try:
            fence, rally = read_fence_and_rally(self.vehicle.missions)
            fence_error = None
        except (GcsError, FenceError) as exc:  # no answer, or lists that are no fence: the mission still counts
            fence, rally, fence_error = self.held.fence, self.held.rally, f"{why}: {exc}"
        with self._held_lock:
            self.held = HeldMission(self.held.revision + 1, tuple(items), time.time(), why, fence=fence, rally=rally,
                                    fence_error=fence_error)  # fmt: skip
        self.fleet.notify()
        return items

    def companion_texts_since(self, since_wall: float, wait_s: float) -> list[str]:
        """The companion's STATUSTEXTs received at ``since_wall`` or later, waiting up to ``wait_s`` for a first one
        (blocking: call it from a worker thread)."""
        deadline = time.monotonic() + wait_s
        with self._text_lock:
            while True:
                texts = [text for at, text in self.companion.texts if at >= since_wall]
                left = deadline - time.monotonic()
                if texts or left <= 0:
                    return texts
                self._text_lock.wait(left)

    def companion_view(self) -> dict:
        c = self.companion
        now = time.monotonic()
        age = None if c.last_heartbeat_mono is None else now - c.last_heartbeat_mono
        present = age is not None and age < self.fleet.companion_lost_after_s
        state = self.vehicle.state
        values, errors = {}, {}
        for name in contract.TELEMETRY_NAMES:
            nv = state.named(name)
            if nv is not None and nv.component == contract.COMPONENT_ID:
                value = nv.value
                check = _CHECKED_VALUES.get(name)
                if check is not None and value is not None:
                    try:
                        value = check(value)
                    except ValueError as exc:
                        value, errors[name] = None, str(exc)
                values[name] = {"value": value, "age_s": nv.age_s}
        return {
            "present": present, "heartbeat_age_s": age,
            "engaged": present and c.system_status == mavlink.MAV_STATE_ACTIVE,
            "backend": contract.BACKEND_OF_CUSTOM_MODE.get(c.custom_mode or 0) if present else None,
            "values": values, "value_errors": errors, "last_text": c.last_text, "last_text_at": c.last_text_at,
            "texts": [{"at": at, "text": text} for at, text in list(c.texts)[-5:]],
        }  # fmt: skip

    def view(self, stale_after_s: float) -> dict:
        """Everything the page shows about this boat, JSON-ready."""
        state = self.vehicle.state
        out = state.to_dict()
        out["messages"] = [m for m in out["messages"][-8:]]
        out.pop("named_values", None)
        comp = self.companion_view()
        rudder_age = None if self.rudder_at is None else time.monotonic() - self.rudder_at
        ages = [a for a in (state.heartbeat_age_s, state.position_age_s) if a is not None]
        alarms = []
        down = self.fleet.stop_process_down()
        if down is not None:
            alarms.append(f"STOP PROCESS DOWN: {down}")
        if state.link is LinkState.LOST:
            alarms.append("LINK LOST: no HEARTBEAT from the flight controller")
        elif not ages or max(ages) > stale_after_s:
            worst = max(ages) if ages else None
            alarms.append("TELEMETRY STALE" + (f": newest position {worst:.1f} s old" if worst is not None else ""))
        fence = fence_view(state, stale_after_s)
        # a disarmed boat outside its fence (at the slip, on the trailer) is no emergency, and Rover refuses to arm
        # it there (docs/design/ardupilot.md#geofence): the badge says so; armed, or not known to be disarmed, alarms
        if fence.state is FenceState.BREACHED and not fence.stale and state.armed is not False:
            alarms.append("FENCE BREACHED" + (f" ({fence.breach_count} so far)" if fence.breach_count else ""))
        quality = self.link_monitor.quality(self.system_id)
        alarms += link_alarms(quality, state.link is LinkState.LOST)
        out.update(
            companion=comp, rudder_pct=self.rudder_pct, rudder_age_s=rudder_age, rx_wall=self.last_rx_wall,
            alarms=alarms, upload=None if self.upload is None else self.upload.to_dict(),
            estop=None if self.stop is None or self.stop.last is None else self.stop.last.to_dict(),
            mission_busy=self.vehicle.missions.busy, mission_held=self.held.summary(), fence=fence.to_dict(),
            # what the frames carry: we sign ours, and the FC's last HEARTBEAT had a signature our key checks
            signed=self.conn.signing and bool(self.fc_signed),
            link=link_view(out["link"], quality, self.fleet.stream_governors[self.conn].plan, self.gaps.report()),
        )  # fmt: skip
        return out

    def sample(self, now_wall: float) -> list[float | None] | None:
        """Append one history row (at most HISTORY_HZ): [t, lat, lon, xte_fc, xte_companion, rudder_pct,
        companion_cmd, yaw_dist, xte_sd, *web.link_view.LINK_COLUMNS] (``web.live.HISTORY_COLUMNS``); the row, or
        None when it is not time yet."""
        if now_wall - self._last_sample < 1.0 / HISTORY_HZ:
            return None
        self._last_sample = now_wall
        state = self.vehicle.state
        comp = self.companion_view()["values"]

        def val(name: str) -> float | None:
            entry = comp.get(name)
            return None if entry is None or entry["age_s"] > self.fleet.stale_after_s else entry["value"]

        fresh_rudder = self.rudder_at is not None and time.monotonic() - self.rudder_at < self.fleet.stale_after_s
        row = [now_wall, state.lat_deg, state.lon_deg, state.cross_track_error_m, val("xte_m"),
               self.rudder_pct if fresh_rudder else None, val("cmd_d"), val("yaw_dist"), val(contract.XTE_SD),
               *link_row(self.link_monitor.quality(self.system_id))]  # fmt: skip
        self.history.append(row)
        return row


class Fleet:
    """Every link and every boat heard on them."""

    def __init__(
        self, links: list[str], *, telemetry_hz: int = 5, history_s: float = 300.0, stale_after_s: float = 3.0,
        companion_lost_after_s: float = 3.0, on_new_boat: Callable[[BoatEntry], None] | None = None,
        signing_key: bytes | None = None, stop_process: StopProcess | None = None,
    ) -> None:  # fmt: skip
        """``links`` are opened here; ``stop_process``, when they are its routed ports, is closed with the fleet."""
        self.stop_process = stop_process
        self.telemetry_hz = telemetry_hz
        self.history_s = history_s
        self.stale_after_s = stale_after_s
        self.companion_lost_after_s = companion_lost_after_s
        self._on_new_boat = on_new_boat
        self.boats: dict[int, BoatEntry] = {}
        self._lock = threading.Lock()
        self._listeners: list[Callable[[], None]] = []
        self.pool = ThreadPoolExecutor(max_workers=16, thread_name_prefix="vehicle-command")
        self._job_ids = 0
        self.connections: list[Connection] = []
        for url in links:
            # LinkError naming the connection if it cannot open; with a key, unsigned and replayed frames are dropped
            self.connections.append(Connection(url, signing_key=signing_key))
        # loss, round trip and radio status of each link (gcs.link_monitor), before any boat is heard on it
        self.link_monitors = {conn: LinkMonitor(conn) for conn in self.connections}
        # the telemetry each flight controller is asked for, at ``telemetry_hz`` or what the link can carry
        self.stream_governors = {conn: StreamGovernor(conn, self.link_monitors[conn], telemetry_hz)
                                 for conn in self.connections}  # fmt: skip
        for conn in self.connections:
            conn.subscribe_link(functools.partial(self._on_link, conn))
            for link in conn.vehicles().values():
                self._on_link(conn, link)

    def set_new_boat_handler(self, callback: Callable[[BoatEntry], None]) -> None:
        """``callback(boat)`` for each boat heard from now on, and at once for those already heard."""
        with self._lock:
            self._on_new_boat = callback
            for boat in self.boats.values():
                callback(boat)

    def _on_link(self, conn: Connection, link: VehicleLink) -> None:
        with self._lock:
            if link.system_id in self.boats:
                if link.state is LinkState.REGAINED:
                    self._request_streams(conn, link.system_id)
                    self._read_mission(self.boats[link.system_id], "link regained")  # it may have rebooted
                return
            boat = BoatEntry(conn, link.system_id, self)
            if self._on_new_boat is not None:
                self._on_new_boat(boat)  # its stop thread exists before anyone can find the boat
            self.boats[link.system_id] = boat
        self._request_streams(conn, link.system_id)
        self._read_mission(boat, "connect")
        self.notify()

    def _read_mission(self, boat: BoatEntry, why: str) -> None:
        """Read the boat's mission in the pool; a failure is kept in ``boat.held`` (the page shows it)."""

        def read() -> None:
            with contextlib.suppress(Exception):
                boat.read_mission(why)

        with contextlib.suppress(RuntimeError):  # the pool shut down: the app is closing
            self.pool.submit(read)

    def _request_streams(self, conn: Connection, system_id: int) -> None:
        self.stream_governors[conn].add(system_id)

    def boat(self, system_id: int) -> BoatEntry:
        boat = self.boats.get(system_id)
        if boat is None:
            raise VehicleNotFound(no_vehicle(system_id, self.boats))
        return boat

    def add_listener(self, callback: Callable[[], None]) -> None:
        self._listeners.append(callback)

    def notify(self) -> None:
        for callback in self._listeners:
            callback()

    def start_upload(self, boat: BoatEntry, items: list[MissionItem], mission_id: int, version: int,
                     username: str, on_end: Callable[[UploadJob], None], fence: Fence | None = None,
                     rally: tuple[RallyPoint, ...] = ()) -> UploadJob:  # fmt: skip
        """Start uploading ``items`` in a thread of its own; Busy if a transfer with the boat is running. With a
        ``fence`` or ``rally`` points, both lists go too (``gcs.plan_transfer.upload_plan``: put back if a later
        list fails); without, the boat's own fence and rally points are left as they are."""
        with self._lock:
            if (boat.upload is not None and boat.upload.state == "running") or boat.vehicle.missions.busy:
                raise Busy(f"vehicle {boat.system_id}: a mission transfer is already running; wait for it to end")
            self._job_ids += 1
            job = UploadJob(self._job_ids, boat.system_id, mission_id, version, username, len(items), items)
            boat.upload = job

        def progress(done: int, total: int) -> None:
            job.sent, job.total = done, total
            self.notify()

        def run() -> None:
            try:
                plan = MissionPlan(items=tuple(items), fence=fence or Fence(), rally=rally)
                job.report = upload_plan(boat.vehicle.missions, plan, progress=progress).mission
                job.sent = job.total
                # what the boat holds now, read back from it before the job is done (the page draws that copy)
                with contextlib.suppress(Exception):  # kept as the held copy's error; the upload itself went well
                    boat.read_mission(f"upload {job.id} verified")
                job.state = "done"
            except Exception as exc:  # MissionError and a closed link alike: the job ends and says why
                job.state, job.error = "failed", str(exc) or type(exc).__name__
                self._read_mission(boat, f"upload {job.id} failed")  # it may have changed it: what is there now?
            finally:
                job.finished_at = time.time()
                try:
                    on_end(job)
                finally:
                    self.notify()

        threading.Thread(target=run, name=f"upload vehicle {boat.system_id}", daemon=True).start()
        return job

    def close(self) -> None:
        for boat in list(self.boats.values()):
            boat.close()
        for monitor in self.link_monitors.values():
            monitor.close()
        for conn in self.connections:
            conn.close()
        self.pool.shutdown(wait=False, cancel_futures=True)
        if self.stop_process is not None:
            self.stop_process.close()

    def stop_process_down(self) -> str | None:
        """Why the stop process (and with it every link routed through it) is down, or None."""
        return None if self.stop_process is None else self.stop_process.down


__all__ = ["BACKEND_FC_MODE", "BoatEntry", "Busy", "Fleet", "HeldMission", "UploadJob",
           "VehicleNotFound", "rudder_percent"]  # fmt: skip
