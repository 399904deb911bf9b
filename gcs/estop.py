"""Emergency stop: forced disarm and HOLD, sent at once, repeated until acknowledged (bounded).

Both COMMAND_LONGs leave in the same instant: MAV_CMD_COMPONENT_ARM_DISARM (param1 0, param2 21196, ArduPilot's
force value: disarm even while moving) and MAV_CMD_DO_SET_MODE HOLD. Each is re-sent every ``retry_interval_s``
(confirmation counter incremented, as the command protocol asks) until its COMMAND_ACK arrives or ``timeout_s``
has passed. It goes straight to ``Connection.send`` (no queue), so a mission transfer in flight on the same link
never delays it, and it needs nothing from the companion.

An ACK alone is not trusted: MAVLink commands carry no transaction id, so a COMMAND_ACK for another
COMPONENT_ARM_DISARM in flight (an ``arm()`` sent a moment before) looks the same. After the ACK the stop
therefore waits (``confirm_timeout_s``) for the flight controller's own HEARTBEAT to show it disarmed, and sends
the forced disarm again for every HEARTBEAT that still shows it armed. It does not wait for the 1 Hz one: right
after the ACK it asks for a HEARTBEAT now (MAV_CMD_REQUEST_MESSAGE, param1 0; ArduPilot and the simulator answer
it), again every ``request_interval_s`` while none comes; a flight controller that ignores it is confirmed by its
next periodic HEARTBEAT, as before.

The result says what was acknowledged and confirmed; it does not raise, because a partial stop (disarmed, HOLD
refused) is still information the operator needs.
"""

from __future__ import annotations

import math
import queue
import time
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.commands import FORCE_ARM_DISARM, CommandRequest, CommandSender, CommandTimeouts, CommandTransaction
from gcs.connection import Connection, Message
from usvcore.rover_modes import RoverMode

FORCED_DISARM = CommandRequest.of(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, FORCE_ARM_DISARM)


@dataclass(frozen=True)
class StopPart:
    """One half of the stop: the command, whether it was accepted, and the vehicle's answer or why none."""

    command: str
    accepted: bool
    answer: str  # 'MAV_RESULT_ACCEPTED', 'refused by vehicle: MAV_RESULT_DENIED', 'no COMMAND_ACK after ...'
    attempts: int
    latency_s: float | None  # first send -> final ACK


@dataclass(frozen=True)
class EstopReport:
    disarm: StopPart
    hold: StopPart
    elapsed_s: float
    #: True: a HEARTBEAT after the ACK shows the vehicle disarmed; False: its HEARTBEATs kept showing it armed;
    #: None: not asked for (confirm_timeout_s = 0), or no HEARTBEAT came in time
    disarm_confirmed: bool | None = None
    #: the disarm's ACK -> the HEARTBEAT that showed it disarmed (None when none did)
    confirm_latency_s: float | None = None
    #: MAV_CMD_REQUEST_MESSAGE (HEARTBEAT) sent to confirm; 0 when no confirmation was asked for
    heartbeat_requests: int = 0

    @property
    def ok(self) -> bool:
        """True when the forced disarm was acknowledged and no HEARTBEAT contradicts it (HOLD is the second line)."""
        return self.disarm.accepted and self.disarm_confirmed is not False

    @property
    def complete(self) -> bool:
        return self.ok and self.hold.accepted

    def summary(self) -> str:
        def part(p: StopPart) -> str:
            return f"{p.command}: {'acknowledged' if p.accepted else p.answer} ({p.attempts} sent)"

        after = "" if self.confirm_latency_s is None else f" {self.confirm_latency_s * 1000:.0f} ms after the ACK"
        confirmed = {
            True: f"; HEARTBEAT shows disarmed{after}",
            False: "; but the vehicle's HEARTBEAT still shows it ARMED",
            None: "",
        }[self.disarm_confirmed]
        return f"emergency stop: {part(self.disarm)}{confirmed}; {part(self.hold)}; {self.elapsed_s * 1000:.0f} ms"


class EmergencyStop:
    """Forced disarm + HOLD for one vehicle."""

    def __init__(
        self,
        conn: Connection,
        target_system: int,
        target_component: int = mavlink.MAV_COMP_ID_AUTOPILOT1,
        *,
        retry_interval_s: float = 0.1,
        timeout_s: float = 3.0,
        confirm_timeout_s: float = 2.5,
        request_interval_s: float = 0.25,
    ) -> None:
        """``confirm_timeout_s``: how long after the ACK to wait for a HEARTBEAT showing disarmed (more than a
        second, so the periodic 1 Hz HEARTBEAT still confirms when the request goes unanswered; 0 = trust the ACK
        alone). ``request_interval_s``: how long to wait for the requested HEARTBEAT before asking again."""
        if not (retry_interval_s > 0 and math.isfinite(retry_interval_s)):
            raise ValueError(f"retry_interval_s must be a positive number, got {retry_interval_s}")
        if not timeout_s >= retry_interval_s:
            raise ValueError(f"timeout_s must be >= retry_interval_s ({retry_interval_s}), got {timeout_s}")
        if not (confirm_timeout_s >= 0 and math.isfinite(confirm_timeout_s)):
            raise ValueError(f"confirm_timeout_s must be a number >= 0, got {confirm_timeout_s}")
        if not (request_interval_s > 0 and math.isfinite(request_interval_s)):
            raise ValueError(f"request_interval_s must be a positive number, got {request_interval_s}")
        self._request_interval_s = request_interval_s
        self._conn = conn
        self._target_system = target_system
        self._confirm_timeout_s = confirm_timeout_s
        self._sender = CommandSender(conn, target_system, target_component)
        self._timeouts = CommandTimeouts(
            ack_timeout_s=retry_interval_s,
            attempts=max(1, math.floor(timeout_s / retry_interval_s + 1e-9)),  # a send every interval
            in_progress_timeout_s=timeout_s,
            total_timeout_s=timeout_s,  # an estop is bounded by its own timeout, IN_PROGRESS or not
        )

    def __call__(self) -> EstopReport:
        start = time.monotonic()
        disarm, hold = self._sender.run(
            [
                FORCED_DISARM,
                CommandRequest.of(
                    mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, RoverMode.HOLD.value
                ),
            ],
            timeouts=self._timeouts,
        )
        confirm = _Confirmation()
        if disarm.result is not None and self._confirm_timeout_s > 0:
            confirm = self._confirm_disarmed(time.monotonic() + self._confirm_timeout_s)
        return EstopReport(
            _part(disarm, "forced disarm"), _part(hold, "HOLD"), time.monotonic() - start,
            disarm_confirmed=confirm.confirmed, confirm_latency_s=confirm.latency_s,
            heartbeat_requests=confirm.requests,
        )  # fmt: skip

    def _confirm_disarmed(self, deadline: float) -> _Confirmation:
        """Ask for the flight controller's HEARTBEAT and wait for one showing it disarmed; insist (forced disarm
        again) on each one that shows it armed."""
        result = _Confirmation()
        acked = time.monotonic()
        beats: queue.SimpleQueue[Message] = queue.SimpleQueue()
        unsubscribe = self._conn.subscribe(beats.put, {"HEARTBEAT"})  # before the request: its answer is not lost
        try:
            while (left := deadline - time.monotonic()) > 0:
                self._conn.send(mavlink.MAVLink_command_long_message(
                    self._target_system, self._sender.target_component, mavlink.MAV_CMD_REQUEST_MESSAGE, 0,
                    mavlink.MAVLINK_MSG_ID_HEARTBEAT, 0, 0, 0, 0, 0, 0,
                ))  # fmt: skip  (its ACK is not awaited: the HEARTBEAT is the answer that matters)
                result.requests += 1
                beat = self._next_beat(beats, min(left, self._request_interval_s))
                if beat is None:
                    continue  # unanswered (lost, or a flight controller that ignores it): ask again
                if not beat.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED:
                    result.confirmed, result.latency_s = True, time.monotonic() - acked
                    return result
                result.confirmed = False  # armed after an ACK: that ACK may have been another command's
                self._sender.run([FORCED_DISARM], timeouts=self._timeouts)
        finally:
            unsubscribe()
        return result

    def _next_beat(self, beats: queue.SimpleQueue[Message], timeout_s: float) -> Message | None:
        """The next HEARTBEAT from the flight controller within ``timeout_s``, or None."""
        until = time.monotonic() + timeout_s
        while (left := until - time.monotonic()) > 0:
            try:
                beat = beats.get(timeout=left)
            except queue.Empty:
                return None
            if is_flight_controller_heartbeat(beat, self._target_system):
                return beat
        return None


@dataclass
class _Confirmation:
    confirmed: bool | None = None
    latency_s: float | None = None
    requests: int = 0


def is_flight_controller_heartbeat(msg: Message, system_id: int) -> bool:
    """A HEARTBEAT of vehicle ``system_id``'s flight controller (not its companion's or a gimbal's)."""
    return msg.get_srcSystem() == system_id and msg.autopilot != mavlink.MAV_AUTOPILOT_INVALID


def _part(tx: CommandTransaction, label: str) -> StopPart:
    if tx.result is not None:
        return StopPart(label, True, "MAV_RESULT_ACCEPTED", tx.attempts, tx.result.elapsed_s)
    reason = str(tx.error).split(": ", 1)[-1] if tx.error is not None else "not finished"
    return StopPart(label, False, reason, tx.attempts, None)
