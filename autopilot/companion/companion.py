"""The companion process: engage on request, follow the mission with the MPC, report, and stop safely.

Threads. The connection's receive thread only checks and files what arrives (telemetry fields checked where they
enter, commands addressed to us queued) and, on a mode change or disarm seen in the flight controller's HEARTBEAT,
halts the output at once under the output lock, so that no command computed before it can go out after it. One
worker thread owns all state: it engages and disengages, runs the control step on every fresh sample, and watches
the timeouts. A helper thread does the blocking requests that may happen while engaged (stream rates, parameters,
mission re-checks, HOLD at the mission's end), so that control never waits on a radio.

Clocks. The control step is timed by the flight controller's timestamps (``time_boot_ms``), so it behaves the same at
real time and at the simulator's speed-up; what watches a peer (stale telemetry, the flight controller's and the
shore's heartbeats) uses the wall clock, because peers beat at wall rates.

Safety. Stale telemetry (``timeouts.telemetry_stale_s``), a lost flight-controller HEARTBEAT, a reboot of the flight
controller, a mode change, a disarm or a lost shore heartbeat (steering back-end) disengage: the rudder overrides are
released (steering) or a zero yaw-rate target is sent while still in GUIDED (yaw-rate), and a STATUSTEXT says why.
A failed solve steers with the controller's safe command and says so. A refused sample is never steered on.
A companion that (re)starts, e.g. after its computer rebooted mid-mission, is disengaged and says so (STATUSTEXT)
as soon as the FC's link is up; it engages only when asked.

The shore-link trap (DESIGN.md): ArduPilot's GCS failsafe is fed by any traffic from SYSID_MYGCS, and the steering
back-end's RC override must come from that id. So the companion watches the shore's own HEARTBEAT (SYSID_MYGCS)
and overrides only while it is fresh: when the shore dies, the overrides stop and the flight controller's failsafe
sees the silence. The yaw-rate back-end sends from its own id and never feeds the failsafe.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import enum
import math
import queue
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from autopilot.companion.backends import Backend, SteeringOutput, throttle_for, thrust_for, yaw_rate_target
from autopilot.companion.config import CompanionConfig, to_toml
from autopilot.companion.engage import FcView, Refusal, engage_refusal
from autopilot.companion.link import (
    COMPONENT_ID,
    FC_COMPONENT,
    FcLink,
    TelemetryError,
    attitude_fields,
    gnss_fields,
    position_fields,
)
from autopilot.companion.log import EngagementLog, StepRecord
from autopilot.companion.mission_plan import MissionPlan, MissionPlanError, plan_mission
from autopilot.companion.steer import NavSample, PathFollower, sensor_preset
from autopilot.gnss_quality import GnssReport, better, reported_sensors
from autopilot.mpc import MpcStatus
from gcs.connection import LinkState, Message, VehicleLink
from gcs.errors import GcsError
from usvcore.mission import MissionItem
from usvcore.rover_modes import mode_name

M = mavlink
#: NAMED_VALUE_FLOAT telemetry rate (wall)
TELEMETRY_PERIOD_S = 0.25
#: the same warning (bad telemetry, failed solves) at most this often (wall)
WARNING_PERIOD_S = 2.0
#: a flight controller whose time_boot_ms goes back by more than this has rebooted
REBOOT_BACKSTEP_S = 1.0
#: samples of ATTITUDE and GLOBAL_POSITION_INT further apart than this (FC time) are not merged into one
MAX_FIELD_SKEW_S = 0.5
FC_PARAMS = ("SYSID_MYGCS", "CRUISE_SPEED", "CRUISE_THROTTLE", "WP_SPEED")
#: the receivers' reports the estimator's noise is taken from (autopilot.gnss_quality)
GNSS_MESSAGES = ("GPS_RAW_INT", "GPS2_RAW")
#: GPS_RAW_INT is asked for at this interval (s, FC time) when the noise is taken from it
GNSS_REPORT_INTERVAL_S = 0.5


class EngageState(enum.Enum):
    STANDBY = "standby"
    ENGAGED = "engaged"


@dataclass
class _Pending:
    """Telemetry fields gathered since the last control step (receive thread)."""

    pos: tuple[float, float, float, float] | None = None
    pos_ms: int | None = None
    att: tuple[float, float] | None = None
    att_ms: int | None = None
    rx_s: float = 0.0


@dataclass(frozen=True)
class _Sample:
    time_ms: int
    lat_deg: float
    lon_deg: float
    vn: float
    ve: float
    heading_rad: float | None
    yaw_rate_rad_s: float | None
    rx_perf_s: float


@dataclass
class CompanionStats:
    """Counters for tests and benchmarks."""

    steps: int = 0
    commands_sent: int = 0
    refused_samples: int = 0
    refused_telemetry: int = 0
    engagements: int = 0
    fallbacks: int = 0
    latencies_ms: deque[float] = field(default_factory=lambda: deque(maxlen=100_000))  # the latest steps


class Companion:
    """The companion autopilot on one flight-controller link. ``start()``, then ``close()``."""

    def __init__(self, config: CompanionConfig, fc_url: str, *, say: Callable[[str], None] = lambda _text: None,
                 signing_key: bytes | None = None) -> None:  # fmt: skip
        self.config = config
        self.backend = Backend(config.backend)
        self.controller = config.controller_config()
        self.model = config.model()
        self._say = say  # local log lines (stdout of the process)
        self.stats = CompanionStats()
        self.state = EngageState.STANDBY
        self._events: queue.Queue[tuple[str, Any]] = queue.Queue()
        self._stopping = threading.Event()
        self._out_lock = threading.Lock()  # held while deciding to send a command and sending it
        self._output_enabled = False  # True only while engaged and not halted (guarded by _out_lock)
        self._pending = _Pending()
        self._rx_lock = threading.Lock()
        self._fc_heartbeat: Message | None = None
        self._fc_heartbeat_wall: float | None = None
        self._position_wall: float | None = None
        self._shore_wall: float | None = None
        self._last_fc_ms: int | None = None
        self._mission_current: tuple[int, int] | None = None
        self._fc_params: dict[str, float] = {}
        self._gnss: dict[str, GnssReport] = {}  # the latest report per receiver (receive thread writes)
        self._noise_grade: str | None = None  # the grade last announced (worker thread)
        self._warned: dict[str, float] = {}
        self._helper = concurrent.futures.ThreadPoolExecutor(max_workers=1, thread_name_prefix="companion-helper")
        # engagement state (worker thread only)
        self._plan: MissionPlan | None = None
        self._items: list[MissionItem] = []
        self._follower: Any = None
        self._applied = 0.0
        self._speed_target: float | None = None
        self._log: EngagementLog | None = None
        self._last_good_wall = 0.0
        self._last_telemetry_wall = 0.0
        self._expected_seqs: deque[int] = deque(maxlen=8)
        self._last_mission_check = 0.0
        self._mission_check_running = False
        self._known_total: int | None = None
        self._steering = SteeringOutput(config.steering.steering_channel, config.steering.throttle_channel,
                                        math.radians(config.steering.rudder_limit_deg))  # fmt: skip
        self.link = FcLink(fc_url, config.fc_system_id, self._heartbeat_status, config.timeouts.fc_heartbeat_s,
                           signing_key=signing_key)  # fmt: skip
        self._worker = threading.Thread(target=self._work, name="companion-worker", daemon=True)
        self._unsubscribe = self.link.conn.subscribe(self._on_message)
        self._unsubscribe_link = self.link.conn.subscribe_link(self._on_link)

    # ============================================================ lifetime
    def start(self) -> Companion:
        self._worker.start()
        return self

    def close(self) -> None:
        if self._stopping.is_set():
            return
        self._events.put(("shutdown", None))
        self._worker.join(5.0)
        self._stopping.set()
        self._unsubscribe()
        self._unsubscribe_link()
        self._helper.shutdown(wait=False, cancel_futures=True)
        self.link.close()

    def __enter__(self) -> Companion:
        return self.start()

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    @property
    def engaged(self) -> bool:
        return self.state is EngageState.ENGAGED

    def _heartbeat_status(self) -> tuple[int, int]:
        status = M.MAV_STATE_ACTIVE if self.state is EngageState.ENGAGED else M.MAV_STATE_STANDBY
        return status, self.backend.custom_mode

    # ============================================================ receive thread
    def _on_link(self, link: VehicleLink) -> None:
        if link.system_id != self.config.fc_system_id:
            return
        self._events.put(("fc_lost" if link.state is LinkState.LOST else "fc_up", link.state))

    def _on_message(self, msg: Message) -> None:
        kind = msg.get_type()
        src_system, src_component = msg.get_srcSystem(), msg.get_srcComponent()
        if kind in ("COMMAND_LONG", "COMMAND_INT"):
            if msg.target_system == self.config.fc_system_id and msg.target_component == COMPONENT_ID:
                self._events.put(("command", msg))
            return
        if kind == "HEARTBEAT":
            if src_system == int(self._fc_params.get("SYSID_MYGCS", 255)) and src_system != self.config.fc_system_id:
                self._shore_wall = time.monotonic()
            elif (src_system, src_component) == (self.config.fc_system_id, FC_COMPONENT) and \
                    msg.autopilot != M.MAV_AUTOPILOT_INVALID:  # fmt: skip
                self._on_fc_heartbeat(msg)
            return
        if (src_system, src_component) != (self.config.fc_system_id, FC_COMPONENT):
            return
        if kind in ("GLOBAL_POSITION_INT", "ATTITUDE"):
            self._on_telemetry(msg)
        elif kind in GNSS_MESSAGES:
            self._on_gnss(msg)
        elif kind == "MISSION_CURRENT":
            current = (int(msg.seq), int(msg.total))
            if current != self._mission_current:
                self._mission_current = current
                self._events.put(("mission_current", current))

    def _on_fc_heartbeat(self, msg: Message) -> None:
        self._fc_heartbeat, self._fc_heartbeat_wall = msg, time.monotonic()
        reason = self._mode_problem(msg)
        if reason is not None and self.state is EngageState.ENGAGED:
            self._halt()  # nothing more goes out from now on
            self._events.put(("disengage", reason))

    def _mode_problem(self, hb: Message) -> str | None:
        if not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED:
            return "vehicle disarmed"
        mode = mode_name(hb.custom_mode, hb.type, hb.autopilot)
        if mode != self.backend.fc_mode:
            return f"mode changed to {mode}"
        return None

    def _halt(self) -> None:
        with self._out_lock:
            self._output_enabled = False

    def _on_gnss(self, msg: Message) -> None:
        try:
            report = gnss_fields(msg)
        except TelemetryError as exc:
            self.stats.refused_telemetry += 1
            self._events.put(("warn", ("gnss", f"ignored: {exc}")))
            return
        self._gnss[report.source] = report  # one assignment: the worker reads whole reports

    def _on_telemetry(self, msg: Message) -> None:
        now = time.perf_counter()
        stamp = int(msg.time_boot_ms)
        try:
            if msg.get_type() == "GLOBAL_POSITION_INT":
                fields_pos = position_fields(msg)
                fields_att = None
            else:
                fields_att = attitude_fields(msg)
                fields_pos = None
        except TelemetryError as exc:
            self.stats.refused_telemetry += 1
            self._events.put(("warn", ("telemetry", f"ignored: {exc}")))
            return
        sample = None
        with self._rx_lock:
            last = self._last_fc_ms
            if last is not None and stamp < last - REBOOT_BACKSTEP_S * 1000:
                self._events.put(("reboot", stamp))
                self._pending = _Pending()
            elif last is not None and stamp < last:
                return  # late (reordered) message: older than what was already used
            self._last_fc_ms = stamp  # newer, or the first after a reboot
            p = self._pending
            if fields_pos is not None:
                p.pos, p.pos_ms = fields_pos, stamp
                self._position_wall = time.monotonic()
            else:
                p.att, p.att_ms = fields_att, stamp
            p.rx_s = now
            if p.pos is not None and p.att is not None and p.pos_ms is not None and p.att_ms is not None:
                if abs(p.pos_ms - p.att_ms) > MAX_FIELD_SKEW_S * 1000:
                    return  # wait for the other message of this instant
                lat, lon, vn, ve = p.pos
                heading, rate = p.att
                sample = _Sample(max(p.pos_ms, p.att_ms), lat, lon, vn, ve, heading, rate, now)
                self._pending = _Pending()
        if sample is not None:
            self._events.put(("sample", sample))

    # ============================================================ worker thread
    def _work(self) -> None:
        # build one controller now: the first MPC imports scipy.linalg and sets OSQP up (a second on a slow machine),
        # which would otherwise delay the first engagement's COMMAND_ACK past a ground station's retry timeout
        from autopilot.mpc import Mpc

        Mpc(self.model, self.controller)
        while True:
            try:
                events = [self._events.get(timeout=0.05)]
            except queue.Empty:
                events = []
            while True:  # drain: handle everything that is waiting, control on the newest sample only
                try:
                    events.append(self._events.get_nowait())
                except queue.Empty:
                    break
            newest: _Sample | None = None
            for kind, value in events:
                if kind == "shutdown":
                    if self.engaged:
                        self._disengage("companion shutting down")
                    return
                if kind == "sample":
                    newest = value
                else:
                    try:
                        self._handle(kind, value)
                    except Exception as exc:  # noqa: BLE001 - a bug must not kill the companion; disengage, say so
                        self._failure(f"{kind}: {type(exc).__name__}: {exc}")
            if newest is not None:
                try:
                    self._control(newest)
                except Exception as exc:  # noqa: BLE001
                    self._failure(f"control step: {type(exc).__name__}: {exc}")
            self._watch()

    def _failure(self, text: str) -> None:
        self._say(f"internal error: {text}")
        if self.engaged:
            self._disengage(f"internal error ({text})")

    def _handle(self, kind: str, value: Any) -> None:
        if kind == "command":
            self._on_command(value)
        elif kind == "disengage":
            if self.engaged:
                self._disengage(value, stop_output=False)
        elif kind == "warn":
            key, text = value
            self._warn(key, text)
        elif kind == "fc_up":
            self._say(f"flight controller {self.config.fc_system_id} {value.value}")
            if not self.engaged:
                self._announce_standby(value)
            self._helper.submit(self._prepare_fc)
        elif kind == "fc_lost":
            self._say("flight controller heartbeat lost")
            if self.engaged:
                self._disengage("flight controller heartbeat lost")
        elif kind == "reboot":
            self._say(f"flight controller {self.config.fc_system_id} rebooted: asking for its streams again")
            if self.engaged:
                self._disengage("flight controller rebooted")
            self._helper.submit(self._prepare_fc)
        elif kind == "mission_current":
            self._on_mission_current(*value)
        elif kind == "mission":
            self._on_mission_checked(value)
        elif kind == "hold_failed":
            self.link.statustext(f"mission complete, but HOLD was refused: {value}", M.MAV_SEVERITY_WARNING)

    def _announce_standby(self, state: LinkState) -> None:
        """Tell the crew, through the FC, that this companion is not steering: after a start (a reboot of the
        companion computer mid-mission comes back here, never engaged) or when the FC's link comes back."""
        why = "started" if state is LinkState.CONNECTED else "flight controller link back"
        # no "engaged"/"disengaged" in it: those words report engagements (the tests and crews look for them)
        text = f"{why}: standby, not steering ({self.backend.value} back-end); engage it from the shore app"
        self._say(text)
        with contextlib.suppress(GcsError):
            self.link.statustext(text, M.MAV_SEVERITY_NOTICE)

    def _prepare_fc(self) -> None:
        """Helper thread: ask for the streams the controller needs and read the parameters it uses."""
        dt = self.controller.sample_time_s
        streams = {M.MAVLINK_MSG_ID_ATTITUDE: dt, M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: dt,
                   M.MAVLINK_MSG_ID_MISSION_CURRENT: 0.5}  # fmt: skip
        if self.config.sensor_noise == "reported":
            streams[M.MAVLINK_MSG_ID_GPS_RAW_INT] = GNSS_REPORT_INTERVAL_S
        failed = self.link.request_streams(streams)
        if failed:
            self._events.put(("warn", ("streams", "stream request failed: " + "; ".join(failed))))
        self._fc_params = {**self._fc_params, **self.link.read_params(FC_PARAMS)}

    def _warn(self, key: str, text: str, severity: int = M.MAV_SEVERITY_WARNING) -> None:
        now = time.monotonic()
        if now - self._warned.get(key, -math.inf) < WARNING_PERIOD_S:
            return
        self._warned[key] = now
        self._say(text)
        with contextlib.suppress(GcsError):
            self.link.statustext(text, severity)

    # --- commands addressed to us --------------------------------------------------------------------------
    def _on_command(self, msg: Message) -> None:
        command = msg.command
        if command == M.MAV_CMD_MISSION_START:
            refusal = self._engage(msg.param1, msg.param2)
        elif command == M.MAV_CMD_DO_PAUSE_CONTINUE and msg.param1 == 0:
            if self.engaged:
                self._disengage("stopped by request")
            refusal = None
        elif command == M.MAV_CMD_DO_PAUSE_CONTINUE and msg.param1 == 1:
            refusal = self._engage(0.0, 0.0)
        else:
            self.link.ack(command, M.MAV_RESULT_UNSUPPORTED, msg)
            return
        if refusal is None:
            self.link.ack(command, M.MAV_RESULT_ACCEPTED, msg)
            return
        self.link.ack(command, refusal.result, msg)
        self.link.statustext(refusal.text, M.MAV_SEVERITY_WARNING)
        self._say(refusal.text)

    def _view(self, mission_items: int | None) -> FcView:
        now = time.monotonic()
        hb, hb_wall = self._fc_heartbeat, self._fc_heartbeat_wall
        fresh = hb is not None and hb_wall is not None and now - hb_wall <= self.config.timeouts.fc_heartbeat_s
        link = self.link.conn.link(self.config.fc_system_id)
        fresh = fresh and link is not None and link.state is not LinkState.LOST
        return FcView(
            heartbeat_fresh=fresh,
            armed=None if hb is None else bool(hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED),
            mode=None if hb is None else mode_name(hb.custom_mode, hb.type, hb.autopilot),
            position_age_s=None if self._position_wall is None else now - self._position_wall,
            mission_items=mission_items,
            shore_heartbeat_age_s=None if self._shore_wall is None else now - self._shore_wall,
        )

    def _refusal(self, mission_items: int | None) -> Refusal | None:
        shore = self.config.timeouts.shore_heartbeat_s if self.backend is Backend.STEERING else None
        return engage_refusal(self.backend, self._view(mission_items),
                              position_max_age_s=self.config.timeouts.telemetry_stale_s,
                              shore_max_age_s=shore)  # fmt: skip

    def _engage(self, first_item: float, last_item: float) -> Refusal | None:
        if self.engaged:
            return None  # a repeated MISSION_START (a lost ACK) changes nothing
        if first_item != 0 or last_item != 0:
            return Refusal(M.MAV_RESULT_DENIED, f"first/last item {first_item:g}/{last_item:g}: only 0, 0 (the whole "
                           "mission from the current item) is supported")  # fmt: skip
        refusal = self._refusal(None)
        if refusal is not None:
            return refusal
        try:
            items = self.link.download_mission()
        except GcsError as exc:
            return Refusal(M.MAV_RESULT_TEMPORARILY_REJECTED, f"mission download failed: {exc}")
        refusal = self._refusal(len(items))
        if refusal is not None:
            return refusal
        current = self._mission_current[0] if self._mission_current is not None else 1
        try:
            plan = plan_mission(items, current)
        except MissionPlanError as exc:
            return Refusal(M.MAV_RESULT_DENIED, f"mission: {exc}")
        if self.backend is Backend.STEERING and "SYSID_MYGCS" not in self._fc_params:
            self._fc_params = {**self._fc_params, **self.link.read_params(FC_PARAMS)}
        self._start(plan, items)
        self.stats.engagements += 1
        first, last = plan.seq_of(0), plan.seq_of(len(plan.path) - 1)
        self.link.statustext(f"engaged ({self.backend.value}, {self.controller.name}): items {first}..{last}, "
                             f"{len(plan.path)} waypoints")  # fmt: skip
        for note in plan.notes:
            self.link.statustext(note, M.MAV_SEVERITY_WARNING if "skipped" in note else M.MAV_SEVERITY_INFO)
        return None

    def _make_follower(self, plan: MissionPlan) -> Any:
        guidance = self.config.guidance
        radius = guidance.turn_radius_m if guidance.anticipate_turns else 0.0
        return PathFollower(plan.path, self.model, self.controller, sensor_preset(self.config.sensors),
                            radius, acceptance_radius_m=guidance.acceptance_radius_m)  # fmt: skip

    def _start(self, plan: MissionPlan, items: list[MissionItem]) -> None:
        self._plan, self._items = plan, items
        self._known_total = self._mission_current[1] if self._mission_current is not None else None
        self._follower = self._make_follower(plan)
        self._noise_grade = None
        self._applied = 0.0
        self._speed_target = None
        self._expected_seqs.clear()
        self._expected_seqs.append(plan.seq_of(0))
        self._last_good_wall = time.monotonic()
        self._last_mission_check = time.monotonic()
        if self._log is None:
            meta = {
                "backend": self.backend.value, "controller": self.controller.name,
                "command_unit": self.backend.command_unit, "frame": [plan.frame.lat0_deg, plan.frame.lon0_deg],
                "path": [[w.north_m, w.east_m, list(w.sources)] for w in plan.path.waypoints],
                "config": to_toml(self.config),
            }  # fmt: skip
            try:
                self._log = EngagementLog(self.config.log_dir, meta)
            except OSError as exc:
                self._warn("log", f"cannot write the log in {self.config.log_dir}: {exc.strerror or exc}")
        self.state = EngageState.ENGAGED
        with self._out_lock:
            self._output_enabled = True
        self._send_heartbeat()
        self._say(f"engaged: {len(plan.path)} waypoints from item {plan.start_seq}")

    def _send_heartbeat(self) -> None:
        with contextlib.suppress(GcsError):
            self.link.conn.send_heartbeat()

    def _disengage(self, reason: str, *, stop_output: bool = True) -> None:
        """Back to STANDBY: stop (or, after a mode change, only release) the output, close the log, say why."""
        with self._out_lock:
            was_enabled = self._output_enabled
            self._output_enabled = False
            try:
                if self.backend is Backend.STEERING:
                    self.link.send(self._steering.release(self.config.fc_system_id), source_system=self._gcs_id())
                elif stop_output and was_enabled:
                    self.link.send(yaw_rate_target(self.config.fc_system_id, self._last_fc_ms or 0, 0.0, 0.0))
            except GcsError:
                pass
        self.state = EngageState.STANDBY
        self._follower = None
        if self._log is not None:
            self._log.close()
            self._log = None
        self._send_heartbeat()
        with contextlib.suppress(GcsError):
            self.link.statustext(f"disengaged: {reason}", M.MAV_SEVERITY_WARNING)
        self._say(f"disengaged: {reason}")

    def _gcs_id(self) -> int:
        return int(self._fc_params.get("SYSID_MYGCS", 255))

    # --- the mission while engaged --------------------------------------------------------------------------
    def _on_mission_current(self, seq: int, total: int) -> None:
        if not self.engaged or self._plan is None:
            return
        if self._known_total is not None and total != self._known_total:
            self._known_total = total
            self._check_mission()
            return
        self._known_total = total
        if seq in self._expected_seqs or seq == self._plan.seq_of(self._follower.target_index):
            return
        try:
            plan = plan_mission(self._items, seq)
        except MissionPlanError as exc:
            self._disengage(f"current item set to {seq}: {exc}")
            return
        self.link.statustext(f"current item set to {seq} by another station: following from there")
        self._start(plan, self._items)

    def _check_mission(self) -> None:
        if self._mission_check_running:
            return
        self._mission_check_running = True
        self._last_mission_check = time.monotonic()

        def check() -> None:
            try:
                self._events.put(("mission", self.link.download_mission()))
            except GcsError as exc:
                self._events.put(("warn", ("mission", f"mission re-check failed: {exc}")))
                self._events.put(("mission", None))

        self._helper.submit(check)

    def _on_mission_checked(self, items: list[MissionItem] | None) -> None:
        self._mission_check_running = False
        if items is None or not self.engaged or self._plan is None or _same_mission(items, self._items):
            return
        seq = self._mission_current[0] if self._mission_current is not None else 1
        try:
            plan = plan_mission(items, seq)
        except MissionPlanError as exc:
            self._disengage(f"the mission changed: {exc}")
            return
        self.link.statustext(f"mission changed: following it from item {plan.start_seq}")
        for note in plan.notes:
            self.link.statustext(note, M.MAV_SEVERITY_WARNING if "skipped" in note else M.MAV_SEVERITY_INFO)
        self._start(plan, items)

    # --- timeouts -------------------------------------------------------------------------------------------
    def _watch(self) -> None:
        if not self.engaged:
            return
        now = time.monotonic()
        t = self.config.timeouts
        if now - self._last_good_wall > t.telemetry_stale_s:
            self._disengage(f"telemetry stale: no usable position and attitude for {now - self._last_good_wall:.1f} s")
            return
        shore_age = math.inf if self._shore_wall is None else now - self._shore_wall
        if self.backend is Backend.STEERING and shore_age > t.shore_heartbeat_s:
            self._disengage("shore heartbeat lost: overrides released so that the flight controller's GCS "
                            "failsafe sees the dead shore link")  # fmt: skip
            return
        if now - self._last_mission_check > t.mission_check_s:
            self._check_mission()

    # --- the control step -----------------------------------------------------------------------------------
    def _control(self, s: _Sample) -> None:
        if not self.engaged or self._plan is None or self._follower is None:
            return
        plan, follower = self._plan, self._follower
        north, east = plan.frame.to_ne(s.lat_deg, s.lon_deg)
        velocity = (s.vn, s.ve) if self.config.guidance.ground_velocity else (None, None)
        sample = NavSample(time_s=s.time_ms / 1000.0, north_m=north, east_m=east, velocity_north_m_s=velocity[0],
                           velocity_east_m_s=velocity[1], heading_rad=s.heading_rad,
                           yaw_rate_rad_s=s.yaw_rate_rad_s)  # fmt: skip
        if self.config.sensor_noise == "reported":
            self._follow_reported_noise(follower, sample.time_s)
        speed = plan.speeds_m_s[follower.target_index] or self.config.cruise_speed_m_s
        if speed != self._speed_target:
            follower.set_speed(speed)
            self._speed_target = speed
        try:
            step = follower.step(sample, self._applied)
        except ValueError as exc:
            self.stats.refused_samples += 1
            self._warn("sample", f"sample refused, not steered on: {exc}")
            return
        command = step.command
        if not math.isfinite(command):
            self._warn("solver", f"the controller returned {command!r}: not sent")
            return
        self._last_good_wall = time.monotonic()
        ground_speed = math.hypot(s.vn, s.ve)
        sent = self._send_command(command, speed, ground_speed, s.time_ms)
        latency_ms = (time.perf_counter() - s.rx_perf_s) * 1000.0
        self.stats.steps += 1
        if sent:
            self._applied = command
            self.stats.commands_sent += 1
            self.stats.latencies_ms.append(latency_ms)
        initialised = step.estimate.initialised
        if initialised and (step.fallback or step.status is MpcStatus.FAILED):
            self.stats.fallbacks += 1
            self._warn("solver", f"solver failed ({step.status.value}): steering with the safe command")
        est = step.estimate
        self._publish(s.time_ms, est.cross_track_m, est.heading_error_rad, est.disturbance, est.drift_m_s, command)
        if self._log is not None:
            self._log.write(StepRecord(
                wall_time_s=time.time(), fc_time_s=sample.time_s, north_m=north, east_m=east,
                heading_deg=math.degrees(s.heading_rad or 0.0), yaw_rate_deg_s=math.degrees(s.yaw_rate_rad_s or 0.0),
                speed_m_s=ground_speed, target_index=step.target_index, target_seq=plan.seq_of(step.target_index),
                cross_track_m=est.cross_track_m, heading_error_deg=math.degrees(est.heading_error_rad),
                disturbance=est.disturbance, drift_m_s=est.drift_m_s, command=math.degrees(command),
                status=step.status.value, fallback=step.fallback, latency_ms=latency_ms,
            ))  # fmt: skip
        for event in step.events:
            if event.sources:
                self.link.item_reached(event.sources[-1])
        if step.finished:
            self._finish()
        elif step.events:
            seq = plan.seq_of(step.target_index)
            self._expected_seqs.append(seq)
            self.link.set_current(seq)

    def _follow_reported_noise(self, follower: PathFollower, time_s: float) -> None:
        """The estimator's noise from the better receiver's latest report (the preset without one); a change of
        grade (RTK lost, back again) is said once."""
        report = better(self._gnss.get(GNSS_MESSAGES[0]), self._gnss.get(GNSS_MESSAGES[1]))
        model = reported_sensors(report, sensor_preset(self.config.sensors), time_s)
        if model == follower.sensors:
            return
        follower.set_sensors(model)
        if model.name != self._noise_grade:
            self._noise_grade = model.name
            reported = report is not None and model is not sensor_preset(self.config.sensors)
            source = f"{report.source} fix type {report.fix_type}" if reported and report else "no usable fix: preset"
            text = f"measurement noise: {model.name}, {model.position_std_m:.2f} m per axis ({source})"
            self._say(text)
            with contextlib.suppress(GcsError):
                self.link.statustext(text, M.MAV_SEVERITY_INFO)

    def _send_command(self, command: float, target_speed: float, ground_speed: float, time_ms: int) -> bool:
        with self._out_lock:
            if not self._output_enabled:
                return False
            try:
                if self.backend is Backend.STEERING:
                    p = self._fc_params
                    cruise_speed = p.get("CRUISE_SPEED") or self.config.cruise_speed_m_s
                    cruise_throttle = p.get("CRUISE_THROTTLE", 50.0) / 100.0
                    throttle = throttle_for(target_speed, ground_speed, cruise_speed, cruise_throttle,
                                            self.config.steering.speed_gain)  # fmt: skip
                    msg = self._steering.override(self.config.fc_system_id, command, throttle)
                    self.link.send(msg, source_system=self._gcs_id())
                else:
                    p = self._fc_params
                    default_speed = p.get("WP_SPEED") or p.get("CRUISE_SPEED") or self.config.cruise_speed_m_s
                    msg = yaw_rate_target(self.config.fc_system_id, time_ms, command,
                                          thrust_for(target_speed, default_speed))  # fmt: skip
                    self.link.send(msg)
            except GcsError:
                return False
        return True

    def _publish(self, time_ms: int, xte: float, heading_error: float, disturbance: float, drift: float,
                 command: float) -> None:  # fmt: skip
        now = time.monotonic()
        if now - self._last_telemetry_wall < TELEMETRY_PERIOD_S:
            return
        self._last_telemetry_wall = now
        with contextlib.suppress(GcsError):
            self.link.named_values(time_ms, (
                ("xte_m", -xte), ("hdg_err_d", math.degrees(heading_error)), ("yaw_dist", disturbance),
                ("drift_m_s", drift), ("cmd_d", math.degrees(command)),
            ))  # fmt: skip

    def _finish(self) -> None:
        self._disengage("mission complete, HOLD")

        def hold() -> None:
            try:
                self.link.set_mode("HOLD")
            except GcsError as exc:
                self._events.put(("hold_failed", str(exc)))

        self._helper.submit(hold)


def _same_mission(a: list[MissionItem], b: list[MissionItem]) -> bool:
    """Equal missions, whatever item is current (the ``current`` flag moves as the mission is flown)."""
    return len(a) == len(b) and all(replace(x, current=0) == replace(y, current=0) for x, y in zip(a, b, strict=True))
