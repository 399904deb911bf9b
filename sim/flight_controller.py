"""The simulated flight controller: an ArduPilot Rover (boat) as far as MAVLink can tell. No sockets here.

The I/O loop (``sim.runner``) hands every received message that is for us to ``handle(link, msg)``, calls
``step(dt)`` to advance the boat by one control period of simulated time, ``send_telemetry()`` for the streams that
are due and ``tick()`` for the wall-clock timers. Everything we send goes out through ``send(link, msg)``
(``link=None``: every link). The commands are ``sim.command_handlers``, the parameter protocol
``sim.param_protocol``, GUIDED target parsing ``sim.guided_targets``, RC override and MANUAL_CONTROL
``sim.manual_input``, STATUSTEXT ``sim.statustext``; this module holds the modes, arming, failsafes and telemetry.

Clocks (see ``sim.clock``): the boat, the telemetry timestamps and the stream rates use the *simulated* time
``world.time_s``; the GCS failsafe (FS_TIMEOUT), the RC-override timeout (RC_OVERRIDE_TIME), the GUIDED target
timeout and the mission-protocol retries measure a peer, so they use the *wall* clock ``wall()``.

What ArduPilot does and we do too:

- Commands (COMMAND_LONG and COMMAND_INT) addressed to us or broadcast are answered with COMMAND_ACK to the
  sender's system/component on the link they came from. Arming runs pre-arm checks (unless ARMING_CHECK=0 or
  forced with param2 = 21196) and explains a refusal in a ``PreArm:`` STATUSTEXT: not in RTL (Rover's "Mode not
  armable"), a finite position, throttle neutral in MANUAL, no GCS failsafe active, no mission upload running.
- RC_CHANNELS_OVERRIDE (ch1 steering, ch3 throttle) and MANUAL_CONTROL (y steering, z throttle, both -1000..1000)
  only from system SYSID_MYGCS, used only in MANUAL. Any HEARTBEAT, RC override or MANUAL_CONTROL from that
  system resets the GCS-failsafe timer: ArduPilot's trap, docs/design/ardupilot.md#the-shore-link-trap.
- GCS failsafe: FS_GCS_ENABLE != 0, armed, in any mode but RTL and HOLD (MANUAL too), a GCS heartbeat seen once,
  and none for FS_TIMEOUT s -> RC overrides cleared (Rover's ``RC_Channels::clear_overrides``), FS_ACTION (1 RTL,
  2 HOLD, 3 RTL (no SmartRTL here), 4 HOLD; FS_GCS_ENABLE 2 continues AUTO).
- Modes: MANUAL, HOLD, LOITER (keep station here), AUTO (the navigator flies the mission from the mission store,
  reports MISSION_CURRENT / MISSION_ITEM_REACHED / STATUSTEXT, holds station at the end and stays in AUTO; refused
  without a mission), GUIDED (entered holding station), RTL. Rover's other mode numbers are known but refused.
- GUIDED: SET_ATTITUDE_TARGET's body yaw rate is a turn-rate target and its thrust a fraction of the default
  speed (WP_SPEED, else CRUISE_SPEED); such a target older than 3 s (wall) stops the boat ("target not received
  last 3secs, stopping", as Rover's mode_guided); a position target is kept until reached. Local frames as Rover
  reads them (BODY_* offsets in the boat's axes).
- Parameters: list/read/set with PARAM_VALUE (float-cast values, index/count); the list goes to the asking link in
  paced bursts (PARAM_LIST_BURST per PARAM_LIST_GAP_S wall) from ``tick``, as ArduPilot streams it; refused sets
  answer with the unchanged value and a STATUSTEXT naming the parameter and range. SYSID_THISMAV applies at the
  next start.
- Telemetry: group streams (SRn_, REQUEST_DATA_STREAM) capped at ``max_wall_hz`` wall; a stream a peer set with
  SET_MESSAGE_INTERVAL keeps its simulated rate up to ``max_requested_wall_hz`` (``sim.telemetry``).
  NAV_CONTROLLER_OUTPUT.xtrack_error has ArduPilot's sign (+ = left of the track).
- TIMESYNC: a request (tc1 0) is answered with tc1 our clock (ns) and the peer's ts1, on the link it came on.
- Disarmed: rudder centred, no thrust.
- Geofence (``sim.geofence``): FENCE_ENABLE (or MAV_CMD_DO_FENCE_ENABLE, not persisted), FENCE_ACTION (Rover's
  values), FENCE_MARGIN; a new breach while armed gives a CRITICAL STATUSTEXT naming the shape and takes the action.
  RTL (any RTL) goes to the nearest rally point, else home. SYS_STATUS carries the GEOFENCE bits; FENCE_STATUS goes
  in the EXT_STAT stream while the fence is enabled, and to every link at once on a new breach.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import replace

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim import telemetry
from sim.command_handlers import ACCEPTED, CommandHandlers, IncomingCommand, Outcome, Reply
from sim.geofence import FenceStatus, Geofence
from sim.guided_targets import GUIDED_ATTITUDE_TIMEOUT_S, GuidedTargetRefused, attitude_target, position_target
from sim.manual_input import RcOverride, apply_manual_control, apply_rc_override
from sim.mission_server import DEFAULT_ITEM_TIMEOUT_S, DEFAULT_UPLOAD_TIMEOUT_S, MissionServer, MissionStore
from sim.modes import FAILSAFE_MODES, SUPPORTED_MODES, FsAction, FsGcsEnable, Mode, mode_from_number
from sim.nav_params import NavParams
from sim.navigator import NavOutput
from sim.param_protocol import ParamProtocol
from sim.params import MAX_STREAM_LINKS, STREAM_GROUPS, ParamStore
from sim.statustext import Send, Severity, StatusTextSender
from sim.vessel import ActuatorCommand
from usvcore.mission import MissionItem

M = mavlink
NEUTRAL = ActuatorCommand(0.0, 0.0)


class FlightController:
    """Modes, arming, commands, parameters, failsafes and telemetry around a ``World`` and a ``Navigator``.

    Parameters
    ----------
    world
        the physics (``sim.world.World``): ``time_s``, ``frame``, ``step(command, dt)``, ``measure()``.
    navigator
        ``sim.navigator.Navigator`` flying AUTO, GUIDED, RTL and LOITER.
    params
        the parameter table; its values feed the navigator and the failsafes.
    send
        ``send(link, msg)``; ``link=None`` sends on every link.
    link_count
        number of links (one telemetry schedule each).
    wall
        wall clock in seconds (monotonic), for peer timers and the per-stream wall-rate cap.
    boot_unix_s
        the Unix time the simulated clock starts at (SYSTEM_TIME).
    rudder_limit_rad
        full steering deflection (-1..1 steering maps onto +/- this).
    max_wall_hz
        no group (SRn_) stream faster than this in wall time.
    max_requested_wall_hz
        no stream set by SET_MESSAGE_INTERVAL faster than this in wall time (see
        ``sim.telemetry``: a controller that asked for a rate gets it in simulated time at high speed-ups).
    home_alt_m
        altitude reported for the boat and home.
    mission_item_timeout_s
        wall seconds before a missing upload item is requested again (spec default 1.5).
    truth_hz
        if > 0, the true disturbance (``telemetry.TRUTH_NAMES``) as NAMED_VALUE_FLOAT at this simulated
        rate (within the wall cap) on every link; 0 (the default, as on a real boat) sends nothing.
    """

    def __init__(
        self,
        world,
        navigator,
        params: ParamStore,
        *,
        send: Send,
        link_count: int,
        wall: Callable[[], float] = time.monotonic,
        boot_unix_s: float | None = None,
        rudder_limit_rad: float = math.radians(35.0),
        max_wall_hz: float = telemetry.DEFAULT_MAX_WALL_HZ,
        max_requested_wall_hz: float = telemetry.DEFAULT_MAX_REQUESTED_WALL_HZ,
        home_alt_m: float = 0.0,
        truth_hz: float = 0.0,
        mission_item_timeout_s: float = DEFAULT_ITEM_TIMEOUT_S,
    ) -> None:
        self.world = world
        self.navigator = navigator
        self.params = params
        self._send = send
        self._wall = wall
        self.boot_unix_s = time.time() if boot_unix_s is None else boot_unix_s
        self.rudder_limit_rad = rudder_limit_rad
        self.system_id = params.get_int("SYSID_THISMAV")
        self.component_id = M.MAV_COMP_ID_AUTOPILOT1
        self.mode = Mode.HOLD
        self.armed = False
        self._announced_home = navigator.home  # what HOME_POSITION last told the links
        self.home_alt_m = home_alt_m
        self.rc = RcOverride()
        self.last_gcs_heartbeat_wall_s: float | None = None
        self.failsafe_active = False
        self._rc_timed_out = False
        self._guided_attitude_wall_s: float | None = None
        self._last_command = NEUTRAL
        self._nav: NavOutput | None = None  # the last one
        self._nav_params: NavParams | None = None
        self._statustext = StatusTextSender(send)
        self._param_protocol = ParamProtocol(params, send=send, wall=wall, system_id=self.system_id,
                                             warn=lambda text, link: self.statustext(Severity.WARNING, text, link))
        self._commands = CommandHandlers(self, send)
        self._truth = telemetry.Periodic(1.0 / truth_hz, 1.0 / max_wall_hz) if truth_hz > 0 else None
        self.measurement = world.measure()
        self.schedules = [
            telemetry.StreamSchedule(max_wall_hz=max_wall_hz, max_requested_wall_hz=max_requested_wall_hz)
            for _ in range(link_count)
        ]
        for index in range(link_count):
            self._apply_stream_params(index)
        params.on_change(self._param_changed)
        self.mission_store = MissionStore()
        self.geofence = Geofence()
        #: the fence is switched on: FENCE_ENABLE, until MAV_CMD_DO_FENCE_ENABLE says otherwise (as Rover)
        self.fence_enabled = bool(params.get_int("FENCE_ENABLE"))
        self.mission = MissionServer(
            self.mission_store, clock=wall, send=send, on_changed=self._mission_changed, home=self.home_item,
            on_current=self.mission_current_set, system_id=self.system_id, component_id=self.component_id,
            item_timeout_s=mission_item_timeout_s,  # a slow --mission-timeout still leaves room for one re-request:
            upload_timeout_s=max(DEFAULT_UPLOAD_TIMEOUT_S, 2 * mission_item_timeout_s),
        )  # fmt: skip
        self._handlers: dict[str, Callable[[int, mavlink.MAVLink_message], None]] = {
            "HEARTBEAT": self._on_heartbeat,
            "COMMAND_LONG": self._on_command,
            "COMMAND_INT": self._on_command,
            "SET_MODE": self._on_set_mode,
            "PARAM_REQUEST_LIST": self._param_protocol.on_request_list,
            "PARAM_REQUEST_READ": self._param_protocol.on_request_read,
            "PARAM_SET": self._param_protocol.on_set,
            "REQUEST_DATA_STREAM": self._on_request_data_stream,
            "RC_CHANNELS_OVERRIDE": self._on_rc_override,
            "MANUAL_CONTROL": self._on_manual_control,
            "SET_ATTITUDE_TARGET": self._on_set_attitude_target,
            "SET_POSITION_TARGET_GLOBAL_INT": self._on_set_position_target,
            "SET_POSITION_TARGET_LOCAL_NED": self._on_set_position_target,
            "TIMESYNC": self._on_timesync,
        }

    # ============================================================ public API for the I/O loop
    @property
    def time_s(self) -> float:
        return self.world.time_s

    @property
    def home_lat_deg(self) -> float:
        return self.navigator.home[0]  # the navigator's home is the one source of truth (RTL, local items)

    @property
    def home_lon_deg(self) -> float:
        return self.navigator.home[1]

    def distance_from_home_m(self) -> float:
        """The boat's true distance from home (what a telemetry radio's signal fades with)."""
        home_n, home_e = self.world.frame.to_ne(self.home_lat_deg, self.home_lon_deg)
        state = self.world.state
        return math.hypot(state.north_m - home_n, state.east_m - home_e)

    def handle(self, link: int, msg: mavlink.MAVLink_message) -> None:
        """Act on one message that the router says is for us (or broadcast)."""
        if self.mission.handle(link, msg):
            return
        handler = self._handlers.get(msg.get_type())
        if handler is not None:
            handler(link, msg)

    def step(self, dt: float) -> None:
        """Advance the boat by ``dt`` simulated seconds under the current mode's command."""
        self.measurement = self.world.measure()
        self._check_fence()
        command = self._actuator_command()
        self._last_command = command
        self.world.step(command, dt)

    def tick(self) -> None:
        """Wall-clock timers: mission-protocol retries, parameter-list streaming, GCS failsafe, RC-override timeout."""
        self.mission.tick()
        self._param_protocol.tick()
        self._check_gcs_failsafe()
        self._check_rc_timeout()

    def send_telemetry(self) -> None:
        """Every stream that is due, on each link."""
        now, wall = self.time_s, self._wall()
        snapshot = None
        for link, schedule in enumerate(self.schedules):
            for msg_id in schedule.due(now, wall):
                snapshot = snapshot or self.snapshot()
                if msg_id == M.MAVLINK_MSG_ID_FENCE_STATUS and not snapshot.fence.enabled:
                    continue  # Rover sends FENCE_STATUS only while the fence is enabled
                self._send(link, telemetry.BUILDERS[msg_id](snapshot))
        if self._truth is not None and self._truth.due(now, wall):
            env = self.world.environment.current_ne()
            state = self.world.state
            truth = telemetry.Truth(now, self.world.yaw_disturbance_rad_s2(), env[0], env[1], state.north_m,
                                    state.east_m)  # fmt: skip
            for msg in telemetry.truth_values(truth):
                self._send(None, msg)

    def home_item(self) -> MissionItem:
        return MissionItem(seq=0, command=M.MAV_CMD_NAV_WAYPOINT, frame=M.MAV_FRAME_GLOBAL,
                           x=self.home_lat_deg, y=self.home_lon_deg, z=self.home_alt_m)  # fmt: skip

    def snapshot(self) -> telemetry.Snapshot:
        m = self.measurement
        nav = self._nav
        home_ne = self.world.frame.to_ne(self.home_lat_deg, self.home_lon_deg)
        return telemetry.Snapshot(
            time_s=self.time_s, unix_time_s=self.boot_unix_s + self.time_s, lat_deg=m.lat_deg, lon_deg=m.lon_deg,
            alt_m=self.home_alt_m, north_m=m.north_m, east_m=m.east_m, heading_rad=m.heading_rad,
            yaw_rate_rad_s=m.yaw_rate_rad_s, ground_speed_m_s=m.ground_speed_m_s, course_rad=m.course_rad,
            rudder_norm=self._last_command.rudder_rad / self.rudder_limit_rad, throttle=self._last_command.throttle,
            mode=self.mode, armed=self.armed, failsafe=self.failsafe_active,
            mission_seq=self.mission_store.current_seq, mission_count=self.mission_store.download_count(0),
            xtrack_error_m=nav.mavlink_xtrack_error_m if nav else 0.0,
            nav_bearing_rad=nav.nav_bearing_rad if nav else 0.0,
            target_bearing_rad=nav.target_bearing_rad if nav else 0.0, wp_dist_m=nav.wp_dist_m if nav else 0.0,
            rc_channels=self.rc.channels, home_lat_deg=self.home_lat_deg, home_lon_deg=self.home_lon_deg,
            home_north_m=home_ne[0], home_east_m=home_ne[1], gps_fix_type=m.fix_type, gps_h_acc_mm=m.h_acc_mm,
            gps_vel_acc_mm_s=m.vel_acc_mm_s, gps_hdg_acc_deg_e5=m.hdg_acc_deg_e5,
            gps_position_innovation_m=m.position_innovation_m, gps_velocity_innovation_m_s=m.velocity_innovation_m_s,
            fence=self.fence_status(),
        )  # fmt: skip

    def fence_status(self) -> FenceStatus:
        return self.geofence.status(self.mission_store, enabled=self.fence_enabled,
                                    action=self.params.get_int("FENCE_ACTION"))  # fmt: skip

    def statustext(self, severity: Severity, text: str, link: int | None = None) -> None:
        """STATUSTEXT, split into 50-character chunks with a shared id (MAVLink 2) when longer."""
        self._statustext.send(severity, text, link)

    # ============================================================ a bug in the step
    def fail_safe(self, reason: str) -> None:
        """The step raised (a bug): disarm and HOLD at once and say so on every link; the vehicle keeps answering.

        Called by the I/O loop; ``reason`` is the exception in one line."""
        self.armed = False
        self.rc = replace(self.rc, steering=0.0, throttle=0.0)
        self._guided_attitude_wall_s = None
        self._last_command = NEUTRAL
        if self.mode is not Mode.HOLD:
            self.mode = Mode.HOLD
        self.navigator.hold()
        self.statustext(Severity.CRITICAL, f"Internal error, disarmed in HOLD: {reason}")
        self._send(None, telemetry.heartbeat(self.snapshot()))

    def describe_state(self) -> str:
        """One line of what the step worked on, for the error report: time, mode, arming, mission item (and the
        item itself), position, heading, speed, the navigator's activity and tuning."""
        m = self.measurement
        seq = self.mission_store.current_seq
        mission = self.mission_store.mission
        item = mission[seq] if 0 <= seq < len(mission) else None
        return (f"t={self.time_s:.2f} s simulated, mode {self.mode.name}, {'armed' if self.armed else 'disarmed'}, "
                f"mission item {seq} of {len(mission)} ({item}), lat/lon {m.lat_deg!r},{m.lon_deg!r}, heading "
                f"{m.heading_rad!r} rad, speed {m.ground_speed_m_s!r} m/s, activity "
                f"{self.navigator.activity.name}, nav params {self._nav_params}")  # fmt: skip

    # ============================================================ modes
    def set_mode(self, mode: Mode, reason: str = "") -> Outcome:
        """Enter ``mode``; Outcome FAILED with the reason if the simulator does not fly it."""
        if mode not in SUPPORTED_MODES:
            return Outcome(M.MAV_RESULT_FAILED, f"Mode change to {mode.name} failed: not supported here")
        if mode is self.mode:
            return ACCEPTED
        if mode is Mode.AUTO and len(self.mission_store.mission) <= 1:  # Rover's ModeAuto::_enter refuses too
            return Outcome(M.MAV_RESULT_FAILED, "No Mission. Can't set AUTO.")
        self.mode = mode
        self.enter_mode(mode)
        if reason:
            self.statustext(Severity.INFO, f"Mode {mode.name} ({reason})")
        self._send(None, telemetry.heartbeat(self.snapshot()))  # tell everybody at once, as ArduPilot does
        return ACCEPTED

    def enter_mode(self, mode: Mode) -> None:
        """Start ``mode`` on the navigator (also on arming, so AUTO starts from the current item)."""
        nav = self.navigator
        self._guided_attitude_wall_s = None
        if mode is Mode.AUTO:
            nav.start_mission(self.mission_store.mission, self.mission_store.current_seq)
        elif mode is Mode.RTL:
            m = self.measurement
            self.geofence.refresh(self.mission_store)
            nav.rtl(self.geofence.return_point((m.lat_deg, m.lon_deg), (self.home_lat_deg, self.home_lon_deg))[0])
        elif mode in (Mode.LOITER, Mode.GUIDED):  # Rover enters GUIDED holding where it is
            nav.hold_position()
        else:
            nav.hold()

    def _actuator_command(self) -> ActuatorCommand:
        if not self.armed:
            return NEUTRAL
        if self.mode is Mode.MANUAL:
            return ActuatorCommand(self.rc.steering * self.rudder_limit_rad, self.rc.throttle)
        if self.mode is Mode.HOLD:
            return NEUTRAL
        attitude_at = self._guided_attitude_wall_s
        if (
            self.mode is Mode.GUIDED
            and attitude_at is not None
            and self._wall() - attitude_at > GUIDED_ATTITUDE_TIMEOUT_S
        ):
            self._guided_attitude_wall_s = None
            self.navigator.hold()
            self.statustext(Severity.WARNING, "target not received last 3secs, stopping")
        out = self.navigator.update(self.measurement, self.nav_params())
        self._after_nav(out)
        return out.command

    def _after_nav(self, out: NavOutput) -> None:
        """Report what the navigator did: reached items, the current item, its messages (as STATUSTEXT)."""
        self._nav = out
        for seq in out.reached:
            self.mission.item_reached(seq)
        for text in out.messages:  # the navigator's messages carry no severity; its refusals start like these
            warn = text.startswith(("Skipping", "Mission stopped"))
            self.statustext(Severity.WARNING if warn else Severity.INFO, text)
        if out.home_changed and self.navigator.home != self._announced_home:  # a DO_SET_HOME mission item
            self.announce_home()
        if (
            self.mode is Mode.AUTO
            and out.current_seq != self.mission_store.current_seq
            and 0 < out.current_seq < len(self.mission_store.mission)
        ):
            self.mission.set_current(out.current_seq)

    def nav_params(self) -> NavParams:
        """The navigator's tuning from the parameter table (one source of truth: the parameters), cached until
        a parameter changes."""
        if self._nav_params is None:
            self._nav_params = self._build_nav_params()
        return self._nav_params

    def _build_nav_params(self) -> NavParams:
        p = self.params
        return NavParams(
            wp_radius_m=p["WP_RADIUS"], l1_period_s=p["NAVL1_PERIOD"], l1_damping=p["NAVL1_DAMPING"],
            cruise_speed_m_s=p["WP_SPEED"] or p["CRUISE_SPEED"], cruise_throttle=p["CRUISE_THROTTLE"] / 100.0,
            turn_max_g=p["TURN_MAX_G"], str_rat_ff=p["ATC_STR_RAT_FF"], str_rat_p=p["ATC_STR_RAT_P"],
            str_rat_i=p["ATC_STR_RAT_I"], str_rat_imax=p["ATC_STR_RAT_IMAX"], str_rat_max_deg_s=p["ATC_STR_RAT_MAX"],
            speed_p=p["ATC_SPEED_P"], speed_i=p["ATC_SPEED_I"], speed_imax=p["ATC_SPEED_IMAX"],
            loiter_radius_m=p["LOIT_RADIUS"], rudder_limit_rad=self.rudder_limit_rad,
        )  # fmt: skip

    # ============================================================ message handlers
    def _on_heartbeat(self, link: int, msg) -> None:
        if msg.get_srcSystem() == self.params.get_int("SYSID_MYGCS"):
            self._gcs_seen()

    def _on_timesync(self, link: int, msg) -> None:
        """A peer's TIMESYNC request (tc1 0): answered on its link with our clock in tc1 and its ts1 echoed, as
        ArduPilot's ``handle_timesync`` does; the peer times the round trip from its own ts1."""
        if msg.tc1 == 0:
            self._send(link, M.MAVLink_timesync_message(time.monotonic_ns(), msg.ts1))

    def _gcs_seen(self) -> None:
        self.last_gcs_heartbeat_wall_s = self._wall()
        if self.failsafe_active:
            self.failsafe_active = False
            self.statustext(Severity.INFO, "GCS Failsafe Cleared")

    def _on_command(self, link: int, msg) -> None:
        """COMMAND_LONG / COMMAND_INT: the handler's outcome (``sim.command_handlers``), its reason as a STATUSTEXT,
        then the COMMAND_ACK to the sender on its link."""
        request = IncomingCommand.from_message(msg)
        reply = Reply.to(link, msg)
        outcome = self._commands.handle(request, reply)
        if outcome.reason:
            self.statustext(Severity.WARNING, outcome.reason, link)
        self._send(link, M.MAVLink_command_ack_message(request.command, outcome.result, 0, 0, reply.system,
                                                       reply.component))  # fmt: skip

    def _on_set_mode(self, link: int, msg) -> None:
        """Legacy SET_MODE: ACKed with command = SET_MODE's message id, as ArduPilot does."""
        if msg.target_system != self.system_id:
            return
        outcome = self.mode_request(msg.base_mode, msg.custom_mode)
        if outcome.reason:
            self.statustext(Severity.WARNING, outcome.reason, link)
        self._send(link, M.MAVLink_command_ack_message(M.MAVLINK_MSG_ID_SET_MODE, outcome.result, 0, 0,
                                                       msg.get_srcSystem(), msg.get_srcComponent()))  # fmt: skip

    def mode_request(self, base_mode: float, custom_mode: float) -> Outcome:
        if not int(base_mode) & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return Outcome(M.MAV_RESULT_DENIED, "Set mode refused: base_mode lacks CUSTOM_MODE_ENABLED")
        try:
            mode = mode_from_number(custom_mode)
        except ValueError as exc:
            return Outcome(M.MAV_RESULT_FAILED, f"Mode change failed: {exc}")
        return self.set_mode(mode)

    def _param_changed(self, name: str, value: float) -> None:
        self._nav_params = None
        if name == "FENCE_ENABLE":  # a change of the parameter switches the fence, whatever a command did before
            self.fence_enabled = bool(value)
        if name.startswith("SR") and name[2:3].isdigit():
            link = int(name[2])
            if link < len(self.schedules):
                self.schedules[link].set_group_hz(name[4:], value)

    def _apply_stream_params(self, link: int) -> None:
        source = link if link < MAX_STREAM_LINKS else 0  # only SR0..SR3 exist; further links get link 0's rates
        for group in STREAM_GROUPS:
            self.schedules[link].set_group_hz(group, self.params[f"SR{source}_{group}"])

    def _on_request_data_stream(self, link: int, msg) -> None:
        groups = telemetry.DATA_STREAM_GROUPS.get(msg.req_stream_id)
        if groups is None or link >= len(self.schedules):
            return
        rate = msg.req_message_rate if msg.start_stop else 0
        for group in groups:
            self.schedules[link].set_group_hz(group, rate)

    # --- manual input
    def _from_my_gcs(self, msg) -> bool:
        return msg.get_srcSystem() == self.params.get_int("SYSID_MYGCS")

    def _on_rc_override(self, link: int, msg) -> None:
        if not self._from_my_gcs(msg) or msg.target_system not in (0, self.system_id):
            return
        self._gcs_seen()
        apply_rc_override(self.rc, msg, self._wall())
        self._rc_timed_out = False

    def _on_manual_control(self, link: int, msg) -> None:
        if not self._from_my_gcs(msg) or msg.target not in (0, self.system_id):
            return
        self._gcs_seen()
        apply_manual_control(self.rc, msg, self._wall())
        self._rc_timed_out = False

    # --- GUIDED targets (``sim.guided_targets``)
    def _on_set_attitude_target(self, link: int, msg) -> None:
        if msg.target_system != self.system_id or self.mode is not Mode.GUIDED:
            return
        target = attitude_target(msg)
        if target is None:
            return
        self.navigator.turn_rate_command(*target)
        self._guided_attitude_wall_s = self._wall()

    def _on_set_position_target(self, link: int, msg) -> None:
        if msg.target_system != self.system_id or self.mode is not Mode.GUIDED:
            return
        try:
            target = position_target(msg, self.measurement, self.world.frame)
        except GuidedTargetRefused as exc:
            self.statustext(Severity.WARNING, f"GUIDED target refused: {exc}", link)
            return
        if target is None:
            return
        self._guided_attitude_wall_s = None
        self.navigator.goto(*target)

    # ============================================================ home and mission hooks
    def announce_home(self) -> None:
        self._announced_home = self.navigator.home
        self._send(None, telemetry.home_position(self.snapshot()))  # every link learns the new home

    def _mission_changed(self) -> None:
        if self.mode is Mode.AUTO:
            self.enter_mode(Mode.AUTO)

    def mission_current_set(self, seq: int) -> None:
        if self.mode is Mode.AUTO and 0 <= seq < len(self.mission_store.mission):
            self.navigator.set_current(seq)

    # ============================================================ failsafes (wall clock: they watch peers)
    def _check_gcs_failsafe(self) -> None:
        enable = FsGcsEnable(self.params.get_int("FS_GCS_ENABLE"))
        if enable is FsGcsEnable.DISABLED or self.last_gcs_heartbeat_wall_s is None or self.failsafe_active:
            return
        silent_s = self._wall() - self.last_gcs_heartbeat_wall_s
        if silent_s <= self.params["FS_TIMEOUT"] or not self.armed or self.mode not in FAILSAFE_MODES:
            return
        self.failsafe_active = True
        self.rc = RcOverride()  # Rover clears RC overrides on a failsafe
        action = FsAction(self.params.get_int("FS_ACTION"))  # the parameter's range is FsAction's
        if enable == FsGcsEnable.ENABLED_CONTINUE_IN_AUTO and self.mode is Mode.AUTO:
            action = FsAction.NOTHING
        target = action.target
        what = f"switching to {target.name}" if target else "continuing"
        self.statustext(Severity.CRITICAL, f"Failsafe: GCS heartbeat lost for {silent_s:.1f} s, {what}")
        if target is not None:
            self.set_mode(target)

    def _check_fence(self) -> None:
        """Rover's fence check (``sim.geofence``): a new breach while armed is reported and acted on."""
        m, home = self.measurement, (self.home_lat_deg, self.home_lon_deg)
        count = self.geofence.breach_count
        response = self.geofence.respond(
            self.mission_store, self.time_s, (m.lat_deg, m.lon_deg), home, armed=self.armed,
            enabled=self.fence_enabled, action=self.params.get_int("FENCE_ACTION"),
            margin_m=self.params["FENCE_MARGIN"],
        )  # fmt: skip
        if self.geofence.breach_count != count:  # a new breach: every link hears of it now (AC_Fence::record_breach)
            self._send(None, telemetry.fence_status(self.snapshot()))
        if response is None:
            return
        self.statustext(Severity.CRITICAL, response.text)
        if response.disarm:
            self.armed = False
            self._send(None, telemetry.heartbeat(self.snapshot()))
        elif response.mode is not None:
            self.set_mode(response.mode, "fence breach")

    def _check_rc_timeout(self) -> None:
        timeout = self.params["RC_OVERRIDE_TIME"]
        if self.rc.last_wall_s is None or self._rc_timed_out or timeout < 0:
            return
        if self._wall() - self.rc.last_wall_s > timeout:
            self._rc_timed_out = True
            self.rc = replace(self.rc, steering=0.0, throttle=0.0, channels=())
            if self.mode is Mode.MANUAL and self.armed:
                self.statustext(Severity.WARNING, "RC override timed out: steering and throttle neutral")


__all__ = ["FlightController", "NEUTRAL"]
