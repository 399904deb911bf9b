"""``identify-vehicle``: run a turning circle and a +/-15 degree zigzag on the vehicle over MAVLink, identify the
Nomoto K and T with the control core (``autopilot.identification``, eq. 23-27 and the output-error fit), and write a
companion config that ``run --config`` uses.

The operator arms the vehicle and puts it in the back-end's mode (MANUAL for ``steering``, GUIDED for ``yaw-rate``),
as for engaging; the same guard checks it (``autopilot.companion.engage``). Then, timed by the flight controller's
clock:

1. straight run at the cruise speed (``LEAD_IN_S``), command 0;
2. turning circle: the command held at ``CIRCLE_FRACTION`` of its limit for one full turn (a check of K);
3. straight again until the yaw rate has settled;
4. zigzag: the command put over to +/- ``ZIGZAG_FRACTION`` of its limit (15 degrees of rudder with the default
   35 degree limit), switched each time the heading has swung 15 degrees from the course (Fig. 5), for
   ``ZIGZAG_SWITCHES`` switches.

The command is the rudder (steering back-end, RC override with the throttle holding the cruise speed) or the
yaw-rate target (yaw-rate back-end: the plant identified is the flight controller's closed rate loop). It moves at
the configured rate limit, and each sample logs the command in force over the interval before it (what the
actuator held, linear between samples). Everything aborts, releasing the actuators, on a mode change, a disarm,
stale telemetry, more than ``max_time_s`` of flight-controller time or more than ``max_distance_m`` from the start.
The logs go to the log directory as CSV (``python -m autopilot identify`` reads them again).
"""

from __future__ import annotations

import math
import queue
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from autopilot.companion.backends import Backend, SteeringOutput, throttle_for, thrust_for, yaw_rate_target
from autopilot.companion.config import CompanionConfig, to_toml
from autopilot.companion.engage import FcView, engage_refusal
from autopilot.companion.link import (
    FC_COMPONENT,
    FcLink,
    TelemetryError,
    attitude_fields,
    position_fields,
)  # fmt: skip
from autopilot.identification import IdentificationResult, RudderHold, fit_nomoto, turning_circle_gain
from autopilot.maneuver_log import IdentificationError, ManeuverLog, save_csv
from autopilot.maneuver_simulation import ZigzagController
from gcs.connection import Message
from gcs.errors import GcsError
from usvcore.companion_contract import PWM_MAX, PWM_MIN, PWM_TRIM
from usvcore.geo import LocalFrame
from usvcore.rover_modes import mode_name

M = mavlink
LEAD_IN_S = 15.0
CIRCLE_FRACTION = 15.0 / 35.0
ZIGZAG_FRACTION = 15.0 / 35.0
ZIGZAG_SWITCH_RAD = math.radians(15.0)
ZIGZAG_SWITCHES = 6
SETTLE_S = 10.0
SAMPLE_TIMEOUT_S = 2.0  # wall seconds without a sample: abort


class Aborted(RuntimeError):
    """The maneuver stopped early; the message says why."""


class _Vehicle:
    """The identification's view of the vehicle: telemetry samples in a queue, commands out (one thread)."""

    def __init__(self, config: CompanionConfig, url: str, signing_key: bytes | None = None) -> None:
        self.config = config
        self.backend = Backend(config.backend)
        self.link = FcLink(url, config.fc_system_id, lambda: (M.MAV_STATE_ACTIVE, self.backend.custom_mode),
                           config.timeouts.fc_heartbeat_s, signing_key=signing_key)  # fmt: skip
        self.samples: queue.Queue[tuple[int, float, float, float, float, float]] = queue.Queue()
        self.heartbeat: Message | None = None
        self.heartbeat_wall: float | None = None
        self.shore_wall: float | None = None
        self.position_wall: float | None = None
        self._pos: tuple[int, tuple[float, float, float, float]] | None = None
        self.params: dict[str, float] = {}
        self.servo: list[tuple[float, float]] = []  # (FC time s, steering output -1..1) from SERVO_OUTPUT_RAW
        self.link.conn.subscribe(self._on_message, {"HEARTBEAT", "ATTITUDE", "GLOBAL_POSITION_INT",
                                                    "SERVO_OUTPUT_RAW"})  # fmt: skip
        limit = math.radians(config.steering.rudder_limit_deg)
        self.steering = SteeringOutput(config.steering.steering_channel, config.steering.throttle_channel, limit)

    def _on_message(self, msg: Message) -> None:
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if msg.get_type() == "HEARTBEAT":
            if src[0] == int(self.params.get("SYSID_MYGCS", 255)) and src[0] != self.config.fc_system_id:
                self.shore_wall = time.monotonic()
            elif src == (self.config.fc_system_id, FC_COMPONENT) and msg.autopilot != M.MAV_AUTOPILOT_INVALID:
                self.heartbeat, self.heartbeat_wall = msg, time.monotonic()
            return
        if src != (self.config.fc_system_id, FC_COMPONENT):
            return
        if msg.get_type() == "SERVO_OUTPUT_RAW":
            raw = getattr(msg, f"servo{self.config.steering.steering_channel}_raw", 0)
            if PWM_MIN <= raw <= PWM_MAX:  # what the flight controller drives the steering servo with, when
                self.servo.append((msg.time_usec / 1e6, (raw - PWM_TRIM) / (PWM_MAX - PWM_TRIM)))
            return
        try:
            if msg.get_type() == "GLOBAL_POSITION_INT":
                self._pos = (msg.time_boot_ms, position_fields(msg))
                self.position_wall = time.monotonic()
            elif self._pos is not None:
                heading, rate = attitude_fields(msg)
                lat, lon, vn, ve = self._pos[1]
                self.samples.put((msg.time_boot_ms, heading, rate, lat, lon, math.hypot(vn, ve)))
        except TelemetryError:
            return  # never steered on; a stream of them ends as stale telemetry

    def problem(self) -> str | None:
        hb = self.heartbeat
        if hb is None:
            return "no heartbeat from the flight controller"
        if not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED:
            return "vehicle disarmed"
        mode = mode_name(hb.custom_mode, hb.type, hb.autopilot)
        return None if mode == self.backend.fc_mode else f"mode changed to {mode}"

    def view(self) -> FcView:
        now = time.monotonic()
        hb = self.heartbeat
        return FcView(
            heartbeat_fresh=self.heartbeat_wall is not None and now - self.heartbeat_wall < 3.0,
            armed=None if hb is None else bool(hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED),
            mode=None if hb is None else mode_name(hb.custom_mode, hb.type, hb.autopilot),
            position_age_s=None if self.position_wall is None else now - self.position_wall, mission_items=None,
            shore_heartbeat_age_s=None if self.shore_wall is None else now - self.shore_wall,
        )  # fmt: skip

    def command(self, value: float, speed: float, ground_speed: float, time_ms: int) -> None:
        p, c = self.params, self.config
        if self.backend is Backend.STEERING:
            throttle = throttle_for(speed, ground_speed, p.get("CRUISE_SPEED") or c.cruise_speed_m_s,
                                    p.get("CRUISE_THROTTLE", 50.0) / 100.0, c.steering.speed_gain)  # fmt: skip
            self.link.send(self.steering.override(c.fc_system_id, value, throttle),
                           source_system=int(p.get("SYSID_MYGCS", 255)))  # fmt: skip
        else:
            default = p.get("WP_SPEED") or p.get("CRUISE_SPEED") or c.cruise_speed_m_s
            self.link.send(yaw_rate_target(c.fc_system_id, time_ms, value, thrust_for(speed, default)))

    def stop(self) -> None:
        try:
            if self.backend is Backend.STEERING:
                self.link.send(self.steering.release(self.config.fc_system_id),
                               source_system=int(self.params.get("SYSID_MYGCS", 255)))  # fmt: skip
            elif self.problem() is None:
                self.link.send(yaw_rate_target(self.config.fc_system_id, 0, 0.0, 0.0))
        except GcsError:
            pass


def _limits(config: CompanionConfig) -> tuple[float, float]:
    """(command limit, command rate limit) of the back-end, radians."""
    if config.backend == "steering":
        return math.radians(config.steering.rudder_limit_deg), math.radians(config.steering.rudder_rate_deg_s)
    return math.radians(config.yaw_rate.rate_limit_deg_s), math.radians(config.yaw_rate.rate_change_deg_s2)


def fly_maneuvers(vehicle: _Vehicle, *, max_time_s: float, max_distance_m: float,
                  say: Callable[[str], None]) -> tuple[ManeuverLog, ManeuverLog, float]:  # fmt: skip
    """Turning circle then zigzag; returns their logs and the mean speed over the zigzag."""
    config = vehicle.config
    limit, rate_limit = _limits(config)
    speed = config.cruise_speed_m_s
    rows: list[tuple[float, float, float, float, str]] = []  # (t, heading, command held, yaw rate, phase)
    applied = 0.0
    target = 0.0
    start_t: float | None = None
    start_pos: LocalFrame | None = None
    last_t: float | None = None
    phase = "lead-in"
    phase_t = 0.0
    turned = 0.0
    last_heading = 0.0
    zigzag: ZigzagController | None = None
    switches = 0
    speeds: list[float] = []
    while True:
        problem = vehicle.problem()
        if problem is not None:
            raise Aborted(problem)
        try:
            time_ms, heading, rate, lat, lon, ground = vehicle.samples.get(timeout=SAMPLE_TIMEOUT_S)
        except queue.Empty:
            raise Aborted(f"telemetry stale: no sample for {SAMPLE_TIMEOUT_S:g} s") from None
        t = time_ms / 1000.0
        if last_t is not None and t <= last_t:
            continue
        if start_t is None:
            start_t, phase_t, last_heading = t, t, heading
            start_pos = LocalFrame(lat, lon)
        assert start_pos is not None
        if t - start_t > max_time_s:
            raise Aborted(f"maneuver longer than {max_time_s:g} s")
        distance = math.hypot(*start_pos.to_ne(lat, lon))
        if distance > max_distance_m:
            raise Aborted(f"{distance:.0f} m from the start, more than {max_distance_m:g} m")
        dt = config.controller.sample_time_s if last_t is None else t - last_t
        last_t = t
        rows.append((t, heading, applied, rate, phase))
        turned += math.remainder(heading - last_heading, 2.0 * math.pi)
        last_heading = heading
        elapsed = t - phase_t
        if phase == "lead-in" and elapsed >= LEAD_IN_S:
            phase, phase_t, turned = "circle", t, 0.0
            say("turning circle")
        elif phase == "circle" and abs(turned) >= 2.0 * math.pi:
            phase, phase_t = "settle", t
        elif phase == "settle" and elapsed >= SETTLE_S:
            phase, phase_t = "zigzag", t
            zigzag = ZigzagController(heading, ZIGZAG_FRACTION * limit, ZIGZAG_SWITCH_RAD)
            say("zigzag")
        if phase == "circle":
            target = CIRCLE_FRACTION * limit
        elif phase == "zigzag":
            assert zigzag is not None
            side = zigzag.side
            target = zigzag.command(heading)
            switches += int(zigzag.side != side)
            speeds.append(ground)
            if switches >= ZIGZAG_SWITCHES:
                break
        else:
            target = 0.0
        step = rate_limit * dt
        applied = max(-limit, min(limit, applied + max(-step, min(step, target - applied))))
        vehicle.command(applied, speed, ground, time_ms)
    data = np.array([(t, h, u, r) for t, h, u, r, _ in rows])
    phases = np.array([p for *_, p in rows])

    servo = vehicle.servo
    if vehicle.backend is Backend.STEERING and len(servo) > 10 and servo[0][0] <= data[0, 0] <= servo[-1][0]:
        # the steering the flight controller actually applied, on its own clock: the command's transport and
        # queueing delays (which vary with the link and, in a simulator, grow with the speed-up) drop out
        times = np.array([t for t, _ in servo])
        order = np.argsort(times, kind="stable")
        applied_rudder = np.interp(data[:, 0], times[order], np.array([u for _, u in servo])[order] * limit)
        data[:, 2] = applied_rudder

    def part(names: tuple[str, ...]) -> ManeuverLog:
        keep = np.isin(phases, names)
        return ManeuverLog(data[keep, 0], data[keep, 1], data[keep, 2], data[keep, 3])

    # the circle log starts on the straight run (the step onto the circle shows T), the zigzag log on its settle
    return part(("lead-in", "circle")), part(("settle", "zigzag")), float(np.mean(speeds))


#: command delays tried by :func:`fit_with_delay` (s): transport, the flight controller's loop, the servo
DELAYS_S = tuple(i * 0.01 for i in range(13))


def delayed(log: ManeuverLog, delay_s: float) -> ManeuverLog:
    """The log with its command shifted ``delay_s`` later (linear between samples, the first value before)."""
    rudder = np.interp(log.time_s - delay_s, log.time_s, log.rudder_rad)
    return ManeuverLog(log.time_s, log.heading_rad, rudder, log.yaw_rate_rad_s)


def fit_with_delay(log: ManeuverLog) -> tuple[IdentificationResult, float]:
    """The output-error fit (``fit_nomoto``, linear hold) with the command delay that explains the heading best.

    A command acts some time after the sample it answers (the radio or serial link, the flight controller's loop,
    the servo); a fit that ignores it reads the delay as a longer T (about 5 % per 20 ms on HEU-3). The delay is
    chosen from ``DELAYS_S`` by the fit's RMS heading residual; the model keeps no delay (the MPC has none)."""
    best: tuple[float, IdentificationResult, float] | None = None
    error: IdentificationError | None = None
    for delay in DELAYS_S:
        try:
            fit = fit_nomoto(delayed(log, delay), hold=RudderHold.LINEAR)
        except IdentificationError as exc:
            error = exc
            continue
        if best is None or fit.rms_residual_rad < best[0]:
            best = (fit.rms_residual_rad, fit, delay)
    if best is None:
        assert error is not None
        raise error
    return best[1], best[2]


def run_identification(config: CompanionConfig, url: str, out: Path, *, log_dir: Path, max_time_s: float,
                       max_distance_m: float, say: Callable[[str], None],
                       signing_key: bytes | None = None) -> int:  # fmt: skip
    """The ``identify-vehicle`` command; returns the exit code (0 written, 1 aborted or unidentifiable)."""
    if not (math.isfinite(max_time_s) and max_time_s > 0 and math.isfinite(max_distance_m) and max_distance_m > 0):
        say(f"error: --max-time {max_time_s!r} and --max-distance {max_distance_m!r} must be positive")
        return 2
    try:
        vehicle = _Vehicle(config, url, signing_key)
    except GcsError as exc:
        say(f"error: {exc}")
        return 1
    try:
        say(f"identify-vehicle: waiting for the flight controller (back-end {config.backend})")
        deadline = time.monotonic() + 20.0
        refusal = None
        while time.monotonic() < deadline:
            if vehicle.heartbeat is not None and not vehicle.params:
                vehicle.params = vehicle.link.read_params(("SYSID_MYGCS", "CRUISE_SPEED", "CRUISE_THROTTLE",
                                                           "WP_SPEED"))  # fmt: skip
                dt = config.controller.sample_time_s
                vehicle.link.request_streams({M.MAVLINK_MSG_ID_ATTITUDE: dt, M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: dt,
                                              M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: 0.02})  # fmt: skip
            shore = config.timeouts.shore_heartbeat_s if vehicle.backend is Backend.STEERING else None
            refusal = engage_refusal(vehicle.backend, vehicle.view(), shore_max_age_s=shore,
                                     position_max_age_s=config.timeouts.telemetry_stale_s)  # fmt: skip
            if refusal is None or (vehicle.heartbeat is not None and refusal.result == M.MAV_RESULT_DENIED):
                break  # ready, or the operator has not set the vehicle up (not armed, wrong mode): say so now
            time.sleep(0.2)
        if refusal is not None:
            say(f"error: not started: {refusal.reason}")
            vehicle.link.statustext(f"identify-vehicle not started: {refusal.reason}", M.MAV_SEVERITY_WARNING)
            return 1
        vehicle.link.statustext("identify-vehicle: turning circle and zigzag start")
        try:
            circle, zigzag, speed = fly_maneuvers(vehicle, max_time_s=max_time_s, max_distance_m=max_distance_m,
                                                  say=say)  # fmt: skip
        except Aborted as exc:
            vehicle.stop()
            vehicle.link.statustext(f"identify-vehicle aborted: {exc}", M.MAV_SEVERITY_WARNING)
            say(f"error: aborted: {exc}")
            return 1
        vehicle.stop()
        vehicle.link.statustext("identify-vehicle: maneuvers done")
        log_dir.mkdir(parents=True, exist_ok=True)
        stamp = time.strftime("%Y%m%d-%H%M%S", time.gmtime())
        save_csv(circle, log_dir / f"identify-{config.backend}-{stamp}-circle.csv")
        save_csv(zigzag, log_dir / f"identify-{config.backend}-{stamp}-zigzag.csv")
        try:
            fit, delay = fit_with_delay(zigzag)
        except IdentificationError as exc:
            say(f"error: the zigzag does not identify the vehicle: {exc}")
            return 1
        try:
            circle_k = turning_circle_gain(circle.slice(len(circle) // 2, len(circle))).K
        except IdentificationError:
            circle_k = math.nan
        say(f"identified K = {fit.K:.4g}, T = {fit.T:.4g} s (+/- {fit.K_std:.2g}, {fit.T_std:.2g}) at "
            f"U = {speed:.3g} m/s, command delay {delay * 1000:.0f} ms; turning circle K = {circle_k:.4g}")  # fmt: skip
        if config.backend == "steering":
            identified = replace(config, steering=replace(config.steering, K_1_s=fit.K, T_s=fit.T),
                                 cruise_speed_m_s=round(speed, 3))  # fmt: skip
        else:
            identified = replace(config, yaw_rate=replace(config.yaw_rate, K=fit.K, T_s=fit.T),
                                 cruise_speed_m_s=round(speed, 3))  # fmt: skip
        header = (f"# written by identify-vehicle ({config.backend}): zigzag fit K = {fit.K:.6g}, T = {fit.T:.6g} s, "
                  f"turning circle K = {circle_k:.6g}, at {speed:.3g} m/s\n")  # fmt: skip
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(header + to_toml(identified), encoding="utf-8")
        say(f"wrote {out}")
        return 0
    finally:
        vehicle.link.close()
