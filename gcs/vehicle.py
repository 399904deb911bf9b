"""The ``Vehicle`` facade: one vehicle (system id) on a connection, with its state, missions and commands.

::

    with Connection("udpin:127.0.0.1:14550") as conn:
        boat = Vehicle.wait(conn, timeout_s=5)        # first flight controller heard
        boat.missions.upload(load_mission("lake.waypoints").items)
        boat.arm(); boat.start_mission()
        print(boat.state.mode, boat.state.cross_track_error_m)
        report = boat.emergency_stop()                # forced disarm + HOLD, bounded retries
        boat.params.set("WP_SPEED", 2.0)              # confirmed by the vehicle's PARAM_VALUE

Each capability lives in its own module (``state``, ``commands``, ``estop``, ``mission_transfer``, ``params``);
this class only ties them to one target.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import cached_property
from typing import TYPE_CHECKING, Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.commands import CommandResult, Commands, CommandTimeouts
from gcs.connection import Connection
from gcs.estop import EmergencyStop, EstopReport
from gcs.state import StateTracker, VehicleState
from usvcore.rover_modes import RoverMode

if TYPE_CHECKING:
    from gcs.mission_protocol import MissionTimeouts
    from gcs.mission_transfer import MissionClient
    from gcs.params import ParamClient, ParamTimeouts


class Vehicle:
    """One vehicle on ``conn``: ``system_id`` and its flight controller's component (1)."""

    def __init__(
        self,
        conn: Connection,
        system_id: int,
        component_id: int = mavlink.MAV_COMP_ID_AUTOPILOT1,
        *,
        command_timeouts: CommandTimeouts | None = None,
        mission_timeouts: MissionTimeouts | None = None,
        param_timeouts: ParamTimeouts | None = None,
        estop_timeout_s: float = 3.0,
        link_rtt_s: Callable[[], float | None] | None = None,
    ) -> None:
        """The timing of each capability is one value object (defaults: the protocols' values); None = default.
        ``link_rtt_s`` gives the link's measured round trip (s, or None), which mission and parameter transfers
        fit their timeouts to (e.g. ``LinkMonitor.round_trip_s``)."""
        if not 1 <= system_id <= 255:
            raise ValueError(f"system_id must be 1..255, got {system_id}")
        self.conn = conn
        self.system_id = system_id
        self.component_id = component_id
        self.tracker = StateTracker(conn, system_id)
        self.commands = Commands(conn, system_id, component_id, timeouts=command_timeouts or CommandTimeouts())
        self._estop = EmergencyStop(conn, system_id, component_id, timeout_s=estop_timeout_s)
        self._mission_timeouts = mission_timeouts
        self._param_timeouts = param_timeouts
        self._link_rtt_s = link_rtt_s

    @classmethod
    def wait(cls, conn: Connection, system_id: int | None = None, timeout_s: float = 5.0, **kwargs: Any) -> Vehicle:
        """The vehicle ``system_id`` (or the first heard) once its HEARTBEAT arrives; LinkTimeout otherwise."""
        link = conn.wait_vehicle(system_id, timeout_s)
        return cls(conn, link.system_id, **kwargs)

    @property
    def state(self) -> VehicleState:
        return self.tracker.snapshot()

    @cached_property
    def missions(self) -> MissionClient:
        from gcs.mission_transfer import MissionClient

        timeouts: dict[str, Any] = {} if self._mission_timeouts is None else {"timeouts": self._mission_timeouts}
        return MissionClient(self.conn, self.system_id, self.component_id, link_rtt_s=self._link_rtt_s, **timeouts)

    @cached_property
    def params(self) -> ParamClient:
        from gcs.params import ParamClient

        timeouts: dict[str, Any] = {} if self._param_timeouts is None else {"timeouts": self._param_timeouts}
        return ParamClient(self.conn, self.system_id, self.component_id, link_rtt_s=self._link_rtt_s, **timeouts)

    def arm(self) -> CommandResult:
        return self.commands.arm()

    def disarm(self, force: bool = False) -> CommandResult:
        return self.commands.disarm(force)

    def set_mode(self, name: str | RoverMode) -> CommandResult:
        return self.commands.set_mode(name)

    def start_mission(self) -> CommandResult:
        return self.commands.start_mission()

    def set_current(self, seq: int) -> CommandResult:
        return self.commands.set_current(seq)

    def change_speed(self, speed_m_s: float) -> CommandResult:
        return self.commands.change_speed(speed_m_s)

    def rtl(self) -> CommandResult:
        return self.commands.rtl()

    def fence_enable(self, enable: bool) -> CommandResult:
        return self.commands.fence_enable(enable)

    def emergency_stop(self) -> EstopReport:
        """Forced disarm and HOLD at once, repeated until acknowledged; the report says what was acknowledged."""
        return self._estop()

    def close(self) -> None:
        """Stop tracking state (the connection stays open: it may serve other vehicles)."""
        self.tracker.close()

    def __enter__(self) -> Vehicle:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()
