"""The companion process: engage on request, follow the mission with the MPC, report, and stop safely.

This module is the runtime: threads, the link, the control step and the logs. What to do -- engage, re-plan,
disengage, what to tell the crew, when to re-check the mission or ask for the streams again -- is decided by the pure
state machine ``autopilot.companion.engagement.Engagement``: the runtime turns what arrives into its typed events
and carries out the actions it returns.

Threads. The connection's receive thread only checks and files what arrives (``autopilot.companion.receive``:
telemetry fields checked where they enter, commands addressed to us queued as events) and, on a mode change or disarm
seen in the flight controller's HEARTBEAT, halts the output at once under the output lock, so that no command computed
before it can go out after it. One worker thread owns all state: it feeds the events to the engagement and carries
out its actions, runs the control step on every fresh sample (a station hold's in
``autopilot.companion.station_hold``), and ticks the timeouts. A helper thread does the blocking requests that may
happen while engaged (stream rates, parameters, mission re-checks, HOLD at the mission's end), so that control never
waits on a radio.

Clocks. The control step is timed by the flight controller's timestamps (``time_boot_ms``), so it behaves the same at
real time and at the simulator's speed-up; what watches a peer (stale telemetry, the flight controller's and the
shore's heartbeats) uses the wall clock, because peers beat at wall rates.

Safety (decided in ``engagement``). Stale telemetry (``timeouts.telemetry_stale_s``), a lost flight-controller
HEARTBEAT, a reboot of the flight controller, a mode change, a disarm or a lost shore heartbeat (steering back-end)
disengage: the rudder overrides are released (steering) or a zero yaw-rate target is sent while still in GUIDED
(yaw-rate), and a STATUSTEXT says why.
A failed solve steers with the controller's safe command and says so. A refused sample is never steered on.
A companion that (re)starts, e.g. after its computer rebooted mid-mission, is disengaged and says so (STATUSTEXT)
as soon as the FC's link is up; it engages only when asked.

The shore-link trap (docs/design/ardupilot.md#the-shore-link-trap): ArduPilot's GCS failsafe is fed by any traffic
from SYSID_MYGCS, and the steering back-end's RC override must come from that id. So the companion watches the
shore's own HEARTBEAT (SYSID_MYGCS) and overrides only while it is fresh: when the shore dies, the overrides stop
and the flight controller's failsafe sees the silence. The yaw-rate back-end sends from its own id and never feeds the
failsafe.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import gc
import math
import queue
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from autopilot.companion.backends import (
    Backend,
    SteeringOutput,
    station_throttle,
    throttle_for,
    thrust_for,
    yaw_rate_target,
)
from autopilot.companion.config import CompanionConfig, to_toml
from autopilot.companion.engagement import (
    Ack,
    Action,
    CheckMission,
    CommandArrived,
    Continue,
    DownloadForEngage,
    Engagement,
    EngageMissionDownloaded,
    EngageState,
    EnsureGcsParams,
    Event,
    Exit,
    Follow,
    Hold,
    HoldHere,
    HoldRefused,
    InternalError,
    MissionChecked,
    ModeProblem,
    Observed,
    PrepareFc,
    Release,
    RequestStreams,
    Say,
    SetCurrent,
    Shutdown,
    Stepped,
    StreamsRequested,
    Tell,
    Tick,
    Warn,
)
from autopilot.companion.link import FcLink
from autopilot.companion.log import EngagementLog, StepRecord
from autopilot.companion.log_server import LogServer
from autopilot.companion.mission_plan import RoutePlan
from autopilot.companion.receive import GNSS_MESSAGES, NewSample, ReceivedCommand, Receiver
from autopilot.companion.samples import Sample
from autopilot.companion.station_hold import HoldHost, StationHolds
from autopilot.ekf_health import EkfHealth, degraded_sensors
from autopilot.estimator import NavEstimate
from autopilot.follower import FollowerStep, NavSample, PathFollower
from autopilot.gnss_quality import better, reported_sensors
from autopilot.mpc import MpcStatus
from autopilot.station import StationKeeper, StationStep
from gcs.connection import Message
from gcs.errors import GcsError
from usvcore.companion_contract import HOLD_TELEMETRY, XTE, XTE_SD, XTE_SD_NONE
from usvcore.sensors import sensor_preset

M = mavlink
#: NAMED_VALUE_FLOAT telemetry rate (wall)
TELEMETRY_PERIOD_S = 0.25
FC_PARAMS = ("SYSID_MYGCS", "CRUISE_SPEED", "CRUISE_THROTTLE", "WP_SPEED")
#: GPS_RAW_INT is asked for at this interval (s, FC time) when the noise is taken from it
GNSS_REPORT_INTERVAL_S = 0.5


def _command_arrived(msg: Message) -> CommandArrived:
    """The event of a COMMAND_LONG / COMMAND_INT (COMMAND_INT's x, y are degE7)."""
    if msg.get_type() == "COMMAND_INT":
        return CommandArrived(msg.command, msg.param1, msg.param2, msg.param4, msg.x / 1e7, msg.y / 1e7)
    return CommandArrived(msg.command, msg.param1, msg.param2, msg.param4, msg.param5, msg.param6)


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
        self.engagement = Engagement(self.backend, config.timeouts, fc_system_id=config.fc_system_id,
                                     controller_name=self.controller.name)  # fmt: skip
        self._events: queue.Queue[Event | NewSample | ReceivedCommand] = queue.Queue()
        self._command: Message | None = None  # the command being handled (worker thread): what Ack answers
        self._stopping = threading.Event()
        self._out_lock = threading.Lock()  # held while deciding to send a command and sending it
        self._output_enabled = False  # True only while engaged and not halted (guarded by _out_lock)
        self._fc_params: dict[str, float] = {}
        self._rx = Receiver(config.fc_system_id, self.backend, config.timeouts.fc_heartbeat_s,
                            put=self._events.put, shore_id=self._gcs_id, mode_problem=self._on_mode_problem,
                            refused=self._count_refused_telemetry)  # fmt: skip
        self._noise_grade: str | None = None  # the grade last announced (worker thread)
        self._ekf_health = EkfHealth()  # the EKF's verdict on the position fix (worker thread)
        self._helper = concurrent.futures.ThreadPoolExecutor(max_workers=1, thread_name_prefix="companion-helper")
        # the control step's state (worker thread only)
        self._follower: PathFollower | None = None
        self._applied = 0.0
        self._applied_speed = 0.0
        self._speed_target: float | None = None
        self._log: EngagementLog | None = None
        self._last_telemetry_wall = 0.0
        self._steering = SteeringOutput(config.steering.steering_channel, config.steering.throttle_channel,
                                        math.radians(config.steering.rudder_limit_deg))  # fmt: skip
        self.link = FcLink(fc_url, config.fc_system_id, self._heartbeat_status, config.timeouts.fc_heartbeat_s,
                           signing_key=signing_key)  # fmt: skip
        host = HoldHost(item_reached=self.link.item_reached, inform=self._inform, warn=self._warn,
                        refuse=self._refuse_sample, follow_noise=self._follow_reported_noise,
                        applied=lambda: (self._applied, self._applied_speed), steer=self._steer,
                        stepped=self._handle, restart_speed=self._restart_speed)  # fmt: skip
        self._holds = StationHolds(host, self.model, self.controller, cruise_speed_m_s=config.cruise_speed_m_s)
        self._worker = threading.Thread(target=self._work, name="companion-worker", daemon=True)
        # its engagement logs to the shore over this link (LOG_REQUEST_*), never while engaged
        self.log_server = LogServer(self.link.conn, config.fc_system_id, config.log_dir, busy=lambda: self.engaged,
                                    tell=self.link.statustext)  # fmt: skip
        self._unsubscribe = self.link.conn.subscribe(self._rx.on_message)
        self._unsubscribe_link = self.link.conn.subscribe_link(self._rx.on_link)

    # ============================================================ lifetime
    def start(self) -> Companion:
        self._worker.start()
        return self

    def close(self) -> None:
        if self._stopping.is_set():
            return
        self._events.put(Shutdown())
        self._worker.join(5.0)
        self._stopping.set()
        self._unsubscribe()
        self._unsubscribe_link()
        self.log_server.close()
        self._helper.shutdown(wait=False, cancel_futures=True)
        self.link.close()

    def __enter__(self) -> Companion:
        return self.start()

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    @property
    def state(self) -> EngageState:
        return self.engagement.state

    @property
    def engaged(self) -> bool:
        return self.engagement.engaged

    def _heartbeat_status(self) -> tuple[int, int]:
        status = M.MAV_STATE_ACTIVE if self.engaged else M.MAV_STATE_STANDBY
        return status, self.backend.custom_mode

    # ============================================================ receive thread
    def _on_mode_problem(self, reason: str) -> None:
        if self.engaged:
            self._halt()  # nothing more goes out from now on
            self._events.put(ModeProblem(reason))

    def _count_refused_telemetry(self) -> None:
        self.stats.refused_telemetry += 1

    def _halt(self) -> None:
        with self._out_lock:
            self._output_enabled = False

    # ============================================================ worker thread
    def _work(self) -> None:
        # build one controller now: the first MPC imports scipy.linalg and sets OSQP up (a second on a slow machine),
        # which would otherwise delay the first engagement's COMMAND_ACK past a ground station's retry timeout
        from autopilot.mpc import Mpc

        Mpc(self.model, self.controller)
        # everything start-up made (scipy, OSQP, pymavlink's dialect: some 60,000 objects) out of the collector's
        # reach: a full collection over them took 20-90 ms, now and then in the middle of a step (the latency p99)
        gc.collect()
        gc.freeze()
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
            newest: Sample | None = None
            for event in events:
                if isinstance(event, NewSample):
                    newest = event.sample
                elif not self._handle(event):
                    return
            if newest is not None:
                try:
                    self._control(newest)
                except Exception as exc:  # noqa: BLE001 - a bug must not kill the companion; disengage, say so
                    self._handle(InternalError(f"control step: {type(exc).__name__}: {exc}"))
            self._handle(Tick())

    def _handle(self, event: Event | ReceivedCommand) -> bool:
        """Feed one event to the engagement and carry its actions out; False when the worker is to stop."""
        try:
            if isinstance(event, ReceivedCommand):
                self._command = msg = event.msg
                event = _command_arrived(msg)
            return self._run(self.engagement.handle(event, time.monotonic(), self._observed()))
        except Exception as exc:  # noqa: BLE001 - a bug must not kill the companion; disengage, say so
            if isinstance(event, InternalError):
                self._say(f"internal error: {event.text}: {type(exc).__name__}: {exc}")
                return True
            return self._handle(InternalError(f"{type(event).__name__}: {type(exc).__name__}: {exc}"))
        finally:
            self._command = None

    def _run(self, actions: list[Action]) -> bool:
        """Carry out the engagement's actions in order; False on Exit."""
        for action in actions:
            match action:
                case Say():
                    self._say(action.text)
                case Tell():
                    with contextlib.suppress(GcsError):
                        self.link.statustext(action.text, action.severity)
                case Ack():
                    if self._command is not None:
                        self.link.ack(self._command.command, action.result, self._command)
                case DownloadForEngage():
                    try:
                        got = EngageMissionDownloaded(tuple(self.link.download_mission()))
                    except GcsError as exc:
                        got = EngageMissionDownloaded(None, str(exc))
                    self._run(self.engagement.handle(got, time.monotonic(), self._observed()))
                case EnsureGcsParams():
                    if "SYSID_MYGCS" not in self._fc_params:
                        self._fc_params = {**self._fc_params, **self.link.read_params(FC_PARAMS)}
                case Follow():
                    self._follow(action.plan, new=action.new)
                case Release():
                    self._release(stop_output=action.stop_output)
                case PrepareFc():
                    self._helper.submit(self._prepare_fc, read_params=True)
                case RequestStreams():
                    self._helper.submit(self._prepare_fc, read_params=False)
                case CheckMission():
                    self._helper.submit(self._check_mission)
                case SetCurrent():
                    self.link.set_current(action.seq)
                case Hold():
                    self._helper.submit(self._hold)
                case HoldHere():
                    self._holds.hold_here(action, self.engagement.plan, self._follower)
                case Continue():
                    self._holds.end_operator_hold(self._follower)
                case Exit():
                    return False
        return True

    def _observed(self) -> Observed:
        """What the receive thread has filed, as the engagement sees it now."""
        return self._rx.observed(self.link.conn.link(self.config.fc_system_id))

    # --- the helper thread's requests (they report back as events) ----------------------------------------
    def _prepare_fc(self, *, read_params: bool) -> None:
        """Ask for the streams the controller needs and (``read_params``) read the parameters it uses."""
        dt = self.controller.sample_time_s
        streams = {M.MAVLINK_MSG_ID_ATTITUDE: dt, M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: dt,
                   M.MAVLINK_MSG_ID_MISSION_CURRENT: 0.5}  # fmt: skip
        if self.config.sensor_noise == "reported":
            streams[M.MAVLINK_MSG_ID_GPS_RAW_INT] = GNSS_REPORT_INTERVAL_S
            streams[M.MAVLINK_MSG_ID_EKF_STATUS_REPORT] = GNSS_REPORT_INTERVAL_S
        failed: list[str] = ["not sent"]
        try:
            failed = self.link.request_streams(streams)
        finally:  # also when it raised: the engagement watches the streams again
            self._events.put(StreamsRequested(tuple(failed)))
        if read_params:
            self._fc_params = {**self._fc_params, **self.link.read_params(FC_PARAMS)}

    def _check_mission(self) -> None:
        try:
            self._events.put(MissionChecked(tuple(self.link.download_mission())))
        except GcsError as exc:
            self._events.put(Warn("mission", f"mission re-check failed: {exc}"))
            self._events.put(MissionChecked(None))

    def _hold(self) -> None:
        try:
            self.link.set_mode("HOLD")
        except GcsError as exc:
            self._events.put(HoldRefused(str(exc)))

    def _warn(self, key: str, text: str) -> None:
        self._run(self.engagement.warn(key, text, time.monotonic()))

    # --- engaged / standby: the output, the follower, the log -------------------------------------------------
    def _make_follower(self, plan: RoutePlan) -> PathFollower:
        guidance = self.config.guidance
        radius = guidance.turn_radius_m if guidance.anticipate_turns else 0.0
        return PathFollower(plan.path, self.model, self.controller, sensor_preset(self.config.sensors),
                            radius, acceptance_radius_m=guidance.acceptance_radius_m)  # fmt: skip

    def _follow(self, plan: RoutePlan, *, new: bool) -> None:
        """Follow ``plan`` from now on (the engagement is already ENGAGED)."""
        self._follower = self._make_follower(plan)
        self._holds.reset()  # a new or changed mission ends a hold
        self._noise_grade = None
        self._applied = 0.0
        self._speed_target = None
        if new:
            self.stats.engagements += 1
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
        with self._out_lock:
            self._output_enabled = True
        self._send_heartbeat()

    def _send_heartbeat(self) -> None:
        with contextlib.suppress(GcsError):
            self.link.conn.send_heartbeat()

    def _release(self, *, stop_output: bool) -> None:
        """Stop (or, after a mode change, only release) the output, drop the follower, close the log."""
        with self._out_lock:
            was_enabled = self._output_enabled
            self._output_enabled = False
            try:
                if self.backend is Backend.STEERING:
                    self.link.send(self._steering.release(self.config.fc_system_id), source_system=self._gcs_id())
                elif stop_output and was_enabled:
                    self.link.send(yaw_rate_target(self.config.fc_system_id, self._rx.last_ms or 0, 0.0, 0.0))
            except GcsError:
                pass
        self._follower = None
        self._holds.reset()
        if self._log is not None:
            self._log.close()
            self._log = None
        self._send_heartbeat()

    def _gcs_id(self) -> int:
        return int(self._fc_params.get("SYSID_MYGCS", 255))

    # --- the control step -----------------------------------------------------------------------------------
    def _control(self, s: Sample) -> None:
        plan, follower = self.engagement.plan, self._follower
        if not self.engaged or plan is None or follower is None:
            return
        north, east = plan.frame.to_ne(s.lat_deg, s.lon_deg)
        self._holds.last_ne = (north, east)
        velocity = (s.vn, s.ve) if self.config.guidance.ground_velocity else (None, None)
        sample = NavSample(time_s=s.time_ms / 1000.0, north_m=north, east_m=east, velocity_north_m_s=velocity[0],
                           velocity_east_m_s=velocity[1], heading_rad=s.heading_rad,
                           yaw_rate_rad_s=s.yaw_rate_rad_s)  # fmt: skip
        self._follow_reported_noise(follower, sample.time_s)
        speed = plan.speeds_m_s[follower.target_index] or self.config.cruise_speed_m_s
        if speed != self._speed_target:
            follower.set_speed(speed)
            self._speed_target = speed
        if self._holds.active is None:
            self._holds.maybe_begin(plan, follower, north, east, sample.time_s)
        if self._holds.active is not None:
            self._holds.keep(plan, follower, s, sample)
            return
        try:
            step = follower.step(sample, self._applied)
        except ValueError as exc:
            self._refuse_sample(exc)
            return
        held = next((ev for ev in step.events if plan.hold_at(ev.index) is not None), None)
        if held is not None:
            # the tracker passed a hold's waypoint before the boat came within HOLD_APPROACH_M (a wheel-over before
            # a corner): hold there all the same; the keeper steers from the next sample on
            for event in step.events[: step.events.index(held)]:
                if event.sources:
                    self.link.item_reached(event.sources[-1])
            self._holds.begin_mission_hold(plan, follower, held.index, sample.time_s)
            self._handle(Stepped(held.index))
            return
        command = step.command
        if not math.isfinite(command):
            self._warn("solver", f"the controller returned {command!r}: not sent")
            return
        failed = step.estimate.initialised and (step.fallback or step.status is MpcStatus.FAILED)
        self._steer(plan, s, sample, step, speed, step.target_index, holding=False, failed=failed)
        for event in step.events:
            if event.sources:
                self.link.item_reached(event.sources[-1])
        self._handle(Stepped(step.target_index, reached=bool(step.events), finished=step.finished))

    def _steer(self, plan: RoutePlan, s: Sample, sample: NavSample, step: FollowerStep | StationStep,
               speed_m_s: float, target_index: int, *, holding: bool, failed: bool) -> None:  # fmt: skip
        """Send one step's command (the path's or a station hold's, ``holding``), count it, say a failed solve,
        publish the telemetry and log the step."""
        command, ground_speed = step.command, math.hypot(s.vn, s.ve)
        sent = self._send_command(command, speed_m_s, ground_speed, s.time_ms, holding=holding)
        latency_ms = (time.perf_counter() - s.rx_perf_s) * 1000.0
        self.stats.steps += 1
        if sent:
            self._applied, self._applied_speed = command, speed_m_s
            self.stats.commands_sent += 1
            self.stats.latencies_ms.append(latency_ms)
        if failed:
            self.stats.fallbacks += 1
            self._warn("solver", f"solver failed ({step.status.value}): steering with the safe command")
        est = step.estimate
        self._publish(s.time_ms, est, command)
        if self._log is not None:
            north, east = plan.frame.to_ne(s.lat_deg, s.lon_deg)
            self._log.write(StepRecord(
                wall_time_s=time.time(), fc_time_s=sample.time_s, north_m=north, east_m=east,
                heading_deg=math.degrees(s.heading_rad or 0.0), yaw_rate_deg_s=math.degrees(s.yaw_rate_rad_s or 0.0),
                speed_m_s=ground_speed, target_index=target_index, target_seq=plan.seq_of(target_index),
                cross_track_m=est.cross_track_m, heading_error_deg=math.degrees(est.heading_error_rad),
                disturbance=est.disturbance, drift_m_s=est.drift_m_s, command=math.degrees(command),
                status=step.status.value, fallback=step.fallback, latency_ms=latency_ms,
            ))  # fmt: skip

    def _refuse_sample(self, exc: ValueError) -> None:
        self.stats.refused_samples += 1
        self._warn("sample", f"sample refused, not steered on: {exc}")

    def _restart_speed(self) -> None:
        self._applied_speed = 0.0

    def _inform(self, text: str) -> None:
        self._run([Say(text), Tell(text, M.MAV_SEVERITY_INFO)])

    def _follow_reported_noise(self, follower: PathFollower | StationKeeper, time_s: float) -> None:
        """The estimator's noise from the better receiver's latest report (the preset without one), its position
        noise one grade worse while the EKF_STATUS_REPORT says the EKF rejects the fix or has no absolute position
        (``autopilot.ekf_health``); a change of grade (RTK lost, back again, the EKF's verdict) is said once. Only
        with ``sensor_noise = "reported"``."""
        if self.config.sensor_noise != "reported":
            return
        report = better(self._rx.gnss.get(GNSS_MESSAGES[0]), self._rx.gnss.get(GNSS_MESSAGES[1]))
        received = reported_sensors(report, sensor_preset(self.config.sensors), time_s)
        problem = self._ekf_health.update(self._rx.ekf, time_s)
        model = degraded_sensors(received, problem)
        if model == follower.sensors:
            return
        follower.set_sensors(model)
        if model.name != self._noise_grade:
            self._noise_grade = model.name
            reported = report is not None and received is not sensor_preset(self.config.sensors)
            source = f"{report.source} fix type {report.fix_type}" if reported and report else "no usable fix: preset"
            source += f"; {problem}" if problem else ""
            self._inform(f"measurement noise: {model.name}, {model.position_std_m:.2f} m per axis ({source})")

    def _send_command(self, command: float, target_speed: float, ground_speed: float, time_ms: int, *,
                      holding: bool = False) -> bool:  # fmt: skip
        """Send one step's command; ``holding``: ``target_speed`` is the station keeper's speed through the water
        (astern too), given as throttle without ground-speed feedback."""
        with self._out_lock:
            if not self._output_enabled:
                return False
            try:
                if self.backend is Backend.STEERING:
                    p = self._fc_params
                    cruise_speed = p.get("CRUISE_SPEED") or self.config.cruise_speed_m_s
                    cruise_throttle = p.get("CRUISE_THROTTLE", 50.0) / 100.0
                    if holding:
                        throttle = station_throttle(target_speed, cruise_speed, cruise_throttle)
                    else:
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

    def _publish(self, time_ms: int, est: NavEstimate, command: float) -> None:
        """The step's telemetry (usvcore.companion_contract), at most every TELEMETRY_PERIOD_S: the estimate's
        cross-track error (ArduPilot's sign, + = left) with its 1-sigma uncertainty, and the rest."""
        now = time.monotonic()
        if now - self._last_telemetry_wall < TELEMETRY_PERIOD_S:
            return
        self._last_telemetry_wall = now
        sd = est.cross_track_std_m if est.initialised else XTE_SD_NONE
        with contextlib.suppress(GcsError):
            self.link.named_values(time_ms, (
                (XTE, -est.cross_track_m), (XTE_SD, sd), ("hdg_err_d", math.degrees(est.heading_error_rad)),
                ("yaw_dist", est.disturbance), ("drift_m_s", est.drift_m_s), ("cmd_d", math.degrees(command)),
                (HOLD_TELEMETRY[0], self._holds.values[0]), (HOLD_TELEMETRY[1], self._holds.values[1]),
            ))  # fmt: skip
