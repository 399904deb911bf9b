"""The companion's receive thread: check and file what arrives from the flight controller and the shore.

Telemetry fields are checked where they enter (``autopilot.companion.link``), ATTITUDE + GLOBAL_POSITION_INT merged
into samples (``autopilot.companion.samples``), commands addressed to us and what changed queued as events for the
companion's worker thread; what the engagement watches (heartbeats, the streams' ages, MISSION_CURRENT) is filed for
``observed``. A mode change or disarm in the flight controller's HEARTBEAT is handed to the companion at once
(``mode_problem``), which halts its output before any later command can go out.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from autopilot.companion.backends import Backend
from autopilot.companion.engage import FcView
from autopilot.companion.engagement import (
    Event,
    FcLinkChanged,
    FcRebooted,
    MissionCurrentChanged,
    Observed,
    Warn,
    mode_problem,
)
from autopilot.companion.link import (
    FC_COMPONENT,
    TelemetryError,
    attitude_fields,
    ekf_fields,
    gnss_fields,
    position_fields,
)
from autopilot.companion.samples import Sample, SampleMerger
from autopilot.ekf_health import EkfStatus
from autopilot.gnss_quality import GnssReport
from gcs.connection import LinkState, Message, VehicleLink
from usvcore.companion_contract import COMPONENT_ID
from usvcore.rover_modes import mode_name

M = mavlink
#: the receivers' reports the estimator's noise is taken from (autopilot.gnss_quality)
GNSS_MESSAGES = ("GPS_RAW_INT", "GPS2_RAW")
#: the streams the control step needs (their silence, heartbeat fresh, asks for them again: engagement)
TELEMETRY_MESSAGES = ("ATTITUDE", "GLOBAL_POSITION_INT")


@dataclass(frozen=True)
class NewSample:
    """A merged sample for the control step (runtime-only event: the engagement never sees samples)."""

    sample: Sample


@dataclass(frozen=True)
class ReceivedCommand:
    """A command addressed to us, as received (runtime-only event: decoded into ``CommandArrived``)."""

    msg: Message


class Receiver:
    """What the receive thread has filed for one flight controller (``fc_system_id``); events go to ``put``.

    ``shore_id``: the shore's system id (SYSID_MYGCS), whose HEARTBEAT is watched; ``mode_problem``: called with
    the reason when the FC's HEARTBEAT shows a mode or arming the back-end cannot steer in; ``refused``: a message
    whose fields were refused (counted by the companion).
    """

    def __init__(self, fc_system_id: int, backend: Backend, fc_heartbeat_s: float, *,
                 put: Callable[[Event | NewSample | ReceivedCommand], None], shore_id: Callable[[], int],
                 mode_problem: Callable[[str], None], refused: Callable[[], None]) -> None:  # fmt: skip
        self._fc_system_id, self._backend, self._fc_heartbeat_s = fc_system_id, backend, fc_heartbeat_s
        self._put, self._shore_id, self._mode_problem, self._refused = put, shore_id, mode_problem, refused
        self._merger = SampleMerger()  # under _rx_lock (receive thread; the worker reads its last stamp)
        self._rx_lock = threading.Lock()
        self._fc_heartbeat: Message | None = None
        self._fc_heartbeat_wall: float | None = None
        self._position_wall: float | None = None  # the last usable GLOBAL_POSITION_INT
        self._arrived_wall: dict[str, float] = {}  # the last ATTITUDE / GLOBAL_POSITION_INT, usable or not
        self._shore_wall: float | None = None
        self._mission_current: tuple[int, int] | None = None
        self.gnss: dict[str, GnssReport] = {}  # the latest report per receiver (receive thread writes)
        self.ekf: EkfStatus | None = None  # the latest EKF_STATUS_REPORT (receive thread writes)

    @property
    def last_ms(self) -> int | None:
        """The newest FC stamp (``time_boot_ms``) used in a sample."""
        return self._merger.last_ms

    def on_link(self, link: VehicleLink) -> None:
        if link.system_id != self._fc_system_id:
            return
        self._put(FcLinkChanged(link.state))

    def on_message(self, msg: Message) -> None:
        kind = msg.get_type()
        src_system, src_component = msg.get_srcSystem(), msg.get_srcComponent()
        if kind in ("COMMAND_LONG", "COMMAND_INT"):
            if msg.target_system == self._fc_system_id and msg.target_component == COMPONENT_ID:
                self._put(ReceivedCommand(msg))
            return
        if kind == "HEARTBEAT":
            if src_system == self._shore_id() and src_system != self._fc_system_id:
                self._shore_wall = time.monotonic()
            elif (src_system, src_component) == (self._fc_system_id, FC_COMPONENT) and \
                    msg.autopilot != M.MAV_AUTOPILOT_INVALID:  # fmt: skip
                self._on_fc_heartbeat(msg)
            return
        if (src_system, src_component) != (self._fc_system_id, FC_COMPONENT):
            return
        if kind in ("GLOBAL_POSITION_INT", "ATTITUDE"):
            self._on_telemetry(msg)
        elif kind in GNSS_MESSAGES:
            self._on_gnss(msg)
        elif kind == "EKF_STATUS_REPORT":
            self._on_ekf(msg)
        elif kind == "MISSION_CURRENT":
            current = (int(msg.seq), int(msg.total))
            if current != self._mission_current:
                self._mission_current = current
                self._put(MissionCurrentChanged(*current))

    def _on_fc_heartbeat(self, msg: Message) -> None:
        self._fc_heartbeat, self._fc_heartbeat_wall = msg, time.monotonic()
        reason = mode_problem(self._backend, msg)
        if reason is not None:
            self._mode_problem(reason)

    def _on_gnss(self, msg: Message) -> None:
        try:
            report = gnss_fields(msg)
        except TelemetryError as exc:
            self._refused()
            self._put(Warn("gnss", f"ignored: {exc}"))
            return
        self.gnss[report.source] = report  # one assignment: the worker reads whole reports

    def _on_ekf(self, msg: Message) -> None:
        last_ms = self._merger.last_ms  # the message has no stamp: the newest sample's FC time stands in
        try:
            status = ekf_fields(msg, None if last_ms is None else last_ms / 1000.0)
        except TelemetryError as exc:
            self._refused()
            self._put(Warn("ekf", f"ignored: {exc}"))
            return
        self.ekf = status  # one assignment: the worker reads whole reports

    def _on_telemetry(self, msg: Message) -> None:
        now = time.perf_counter()
        stamp = int(msg.time_boot_ms)
        self._arrived_wall[msg.get_type()] = time.monotonic()  # the stream flows, whatever its content
        try:
            if msg.get_type() == "GLOBAL_POSITION_INT":
                fields_pos = position_fields(msg)
                fields_att = None
            else:
                fields_att = attitude_fields(msg)
                fields_pos = None
        except TelemetryError as exc:
            self._refused()
            self._put(Warn("telemetry", f"ignored: {exc}"))
            return
        with self._rx_lock:
            merged = self._merger.add(stamp, now, position=fields_pos, attitude=fields_att)
            if merged.used and fields_pos is not None:
                self._position_wall = time.monotonic()
        if merged.rebooted:
            self._put(FcRebooted(stamp))
        if merged.sample is not None:
            self._put(NewSample(merged.sample))

    def observed(self, link: VehicleLink | None) -> Observed:
        """What has been filed, as the engagement sees it now (``link``: the FC's link as the connection sees it)."""
        now = time.monotonic()
        hb, hb_wall = self._fc_heartbeat, self._fc_heartbeat_wall
        fresh = hb is not None and hb_wall is not None and now - hb_wall <= self._fc_heartbeat_s
        fresh = fresh and link is not None and link.state is not LinkState.LOST
        view = FcView(
            heartbeat_fresh=fresh,
            armed=None if hb is None else bool(hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED),
            mode=None if hb is None else mode_name(hb.custom_mode, hb.type, hb.autopilot),
            position_age_s=None if self._position_wall is None else now - self._position_wall,
            mission_items=None,
            shore_heartbeat_age_s=None if self._shore_wall is None else now - self._shore_wall,
        )
        arrived = [self._arrived_wall.get(kind) for kind in TELEMETRY_MESSAGES]
        telemetry_age = None if None in arrived else now - min(t for t in arrived if t is not None)
        return Observed(view, self._mission_current, telemetry_age, None if hb_wall is None else now - hb_wall)
