"""Commands with COMMAND_ACK (MAVLink command protocol): retries, IN_PROGRESS, results mapped to exceptions.

The protocol (mavlink.io, services/command): the sender sends COMMAND_LONG and waits for COMMAND_ACK; with no ACK
before a timeout it sends the command again with ``confirmation`` incremented (0 first, 1 on the first retry...).
MAV_RESULT_IN_PROGRESS means "working on it": stop resending and wait (longer) for the final ACK. Every other
result is final. Raw MAV_RESULT numbers never leave this module: ACCEPTED returns a ``CommandResult``, the rest
raise ``CommandDenied`` (with the MAV_RESULT name), ``CommandUnsupported`` or ``CommandTimeout``.

``CommandTransaction`` is the pure state machine (messages in, messages out, a clock passed in), tested with a
fake clock; ``CommandSender`` runs it over a ``Connection``; ``Commands`` are the named vehicle commands.
"""

from __future__ import annotations

import enum
import math
import queue
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.connection import Connection, Message
from gcs.errors import CommandDenied, CommandError, CommandTimeout, CommandUnsupported
from gcs.statustext import StatusTextJoiner
from usvcore.rover_modes import RoverMode, mode_from_name, mode_name

#: ArduPilot's magic param2 for MAV_CMD_COMPONENT_ARM_DISARM: disarm even while moving / failing checks
FORCE_ARM_DISARM = 21196.0


def command_label(command: int) -> str:
    """'COMPONENT_ARM_DISARM' for 400; 'command 12345' for an id MAVLink does not define."""
    entry = mavlink.enums["MAV_CMD"].get(command)
    return entry.name.removeprefix("MAV_CMD_") if entry is not None else f"command {command}"


@dataclass(frozen=True)
class CommandTimeouts:
    """Retry policy. Defaults as MAVSDK's command sender: 0.5 s per try; we allow 5 tries (lossy radios).

    ``confirm_timeout_s``: after the ACK, how long to wait for the vehicle to show the result (the HEARTBEAT in the
    new mode or arm state, MISSION_CURRENT at the new item); HEARTBEAT comes at 1 Hz, so more than a second.
    """

    ack_timeout_s: float = 0.5
    attempts: int = 5
    in_progress_timeout_s: float = 5.0  # after IN_PROGRESS, how long to wait for the next ACK
    confirm_timeout_s: float = 3.0
    total_timeout_s: float = 30.0  # overall bound, even while the vehicle keeps answering IN_PROGRESS

    def __post_init__(self) -> None:
        if not (self.ack_timeout_s > 0 and math.isfinite(self.ack_timeout_s)):
            raise ValueError(f"ack_timeout_s must be a positive number, got {self.ack_timeout_s}")
        if self.attempts < 1:
            raise ValueError(f"attempts must be >= 1, got {self.attempts}")
        for name in ("in_progress_timeout_s", "confirm_timeout_s", "total_timeout_s"):
            value = getattr(self, name)
            if not (value > 0 and math.isfinite(value)):
                raise ValueError(f"{name} must be a positive number, got {value}")


@dataclass(frozen=True)
class CommandResult:
    """A command the vehicle accepted."""

    command: str  # e.g. 'COMPONENT_ARM_DISARM'
    attempts: int  # COMMAND_LONGs sent (1 + retries)
    elapsed_s: float  # from the first send to the final ACK
    progress_pct: int | None = None  # last IN_PROGRESS percentage, if any


class TransactionState(enum.Enum):
    WAITING_ACK = "waiting for COMMAND_ACK"
    IN_PROGRESS = "vehicle reported IN_PROGRESS"
    ACCEPTED = "accepted"
    FAILED = "failed"


@dataclass(frozen=True)
class CommandRequest:
    """One COMMAND_LONG to send: command id and its 7 params."""

    command: int
    params: tuple[float, float, float, float, float, float, float] = (0.0,) * 7

    @classmethod
    def of(cls, command: int, *params: float) -> CommandRequest:
        if len(params) > 7:
            raise ValueError(f"{command_label(command)}: COMMAND_LONG has 7 params, got {len(params)}")
        padded = tuple(float(p) for p in params) + (0.0,) * (7 - len(params))
        return cls(command, padded)  # type: ignore[arg-type]  # 7 floats: mypy cannot count a padded tuple

    @property
    def label(self) -> str:
        return command_label(self.command)


@dataclass
class CommandTransaction:
    """The command protocol for one COMMAND_LONG, as a pure state machine.

    ``start(now)``, ``on_message(msg, now)`` and ``on_tick(now)`` return the messages to send; when ``done``,
    ``result`` (accepted) or ``error`` (a CommandError) says how it ended. ``next_deadline`` is when ``on_tick`` is
    next due.
    """

    request: CommandRequest
    target_system: int
    target_component: int
    source_system: int
    timeouts: CommandTimeouts = field(default_factory=CommandTimeouts)
    state: TransactionState = TransactionState.WAITING_ACK
    attempts: int = 0
    result: CommandResult | None = None
    error: CommandError | None = None
    progress_pct: int | None = None
    _started_s: float = 0.0
    next_deadline: float = math.inf

    @property
    def done(self) -> bool:
        return self.state in (TransactionState.ACCEPTED, TransactionState.FAILED)

    def start(self, now: float) -> list[Message]:
        self._started_s = now
        return self._send(now)

    def matches(self, msg: Message) -> bool:
        """Is ``msg`` the COMMAND_ACK for our command from our target (and addressed to us, or to everyone)?"""
        if msg.get_type() != "COMMAND_ACK" or msg.command != self.request.command:
            return False
        if msg.get_srcSystem() != self.target_system:
            return False
        if self.target_component != 0 and msg.get_srcComponent() != self.target_component:
            return False
        target = getattr(msg, "target_system", 0)
        return target in (0, self.source_system)

    def on_message(self, msg: Message, now: float) -> list[Message]:
        if self.done or not self.matches(msg):
            return []
        if msg.result == mavlink.MAV_RESULT_IN_PROGRESS:
            self.state = TransactionState.IN_PROGRESS
            self.progress_pct = int(msg.progress) if getattr(msg, "progress", 255) <= 100 else None
            self.next_deadline = min(now + self.timeouts.in_progress_timeout_s,
                                     self._started_s + self.timeouts.total_timeout_s)  # fmt: skip
            return []
        if msg.result == mavlink.MAV_RESULT_ACCEPTED:
            self.state = TransactionState.ACCEPTED
            self.result = CommandResult(self.request.label, self.attempts, now - self._started_s, self.progress_pct)
        elif msg.result == mavlink.MAV_RESULT_UNSUPPORTED:
            self._fail(CommandUnsupported(self.request.label, "vehicle answered MAV_RESULT_UNSUPPORTED"))
        else:
            self._fail(CommandDenied(self.request.label, msg.result))
        self.next_deadline = math.inf
        return []

    def on_tick(self, now: float) -> list[Message]:
        if self.done or now < self.next_deadline:
            return []
        if now - self._started_s >= self.timeouts.total_timeout_s:
            self._fail(CommandTimeout(
                self.request.label, self.attempts, now - self._started_s,
                f"no final COMMAND_ACK within the overall bound of {self.timeouts.total_timeout_s:.1f} s",
            ))  # fmt: skip
            return []
        if self.state is TransactionState.IN_PROGRESS:
            self._fail(CommandTimeout(
                self.request.label, self.attempts, now - self._started_s,
                f"IN_PROGRESS, then no final COMMAND_ACK for {self.timeouts.in_progress_timeout_s:.1f} s",
            ))  # fmt: skip
            return []
        if self.attempts >= self.timeouts.attempts:
            self._fail(CommandTimeout(self.request.label, self.attempts, now - self._started_s))
            return []
        return self._send(now)

    def cancel(self, reason: str) -> None:
        if not self.done:
            self._fail(CommandError(self.request.label, reason))

    def _fail(self, error: CommandError) -> None:
        self.state = TransactionState.FAILED
        self.error = error
        self.next_deadline = math.inf

    def _send(self, now: float) -> list[Message]:
        confirmation = self.attempts  # 0 on the first send, +1 on each retry (command protocol)
        self.attempts += 1
        self.next_deadline = now + self.timeouts.ack_timeout_s
        return [
            mavlink.MAVLink_command_long_message(
                self.target_system, self.target_component, self.request.command, confirmation & 0xFF,
                *self.request.params,
            )
        ]  # fmt: skip


class CommandSender:
    """Runs command transactions over a connection; several at once (all acknowledged independently)."""

    def __init__(
        self,
        conn: Connection,
        target_system: int,
        target_component: int = mavlink.MAV_COMP_ID_AUTOPILOT1,
        *,
        timeouts: CommandTimeouts = CommandTimeouts(),
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.conn = conn
        self.target_system = target_system
        self.target_component = target_component
        self.timeouts = timeouts
        self._clock = clock

    def run(
        self, requests: Sequence[CommandRequest], *, timeouts: CommandTimeouts | None = None
    ) -> list[CommandTransaction]:
        """Send every request at once and drive them all to their end; return the finished transactions."""
        inbox: queue.SimpleQueue[Message] = queue.SimpleQueue()
        unsubscribe = self.conn.subscribe(inbox.put, {"COMMAND_ACK"})  # subscribe before sending: no lost ACK
        try:
            txs = [
                CommandTransaction(
                    r, self.target_system, self.target_component, self.conn.source_system, timeouts or self.timeouts
                )
                for r in requests
            ]
            now = self._clock()
            for tx in txs:
                self._send_all(tx.start(now))
            while not all(tx.done for tx in txs):
                wait_s = max(0.0, min(tx.next_deadline for tx in txs if not tx.done) - self._clock())
                try:
                    msg = inbox.get(timeout=wait_s)
                except queue.Empty:
                    msg = None
                now = self._clock()
                for tx in txs:
                    if msg is not None:
                        tx.on_message(msg, now)
                    self._send_all(tx.on_tick(now))
            return txs
        finally:
            unsubscribe()

    def send(self, command: int, *params: float, timeouts: CommandTimeouts | None = None) -> CommandResult:
        """One command; CommandResult if accepted, else raises CommandDenied / CommandUnsupported / CommandTimeout.

        A refusal carries the vehicle's own explanation when it sends one (ArduPilot and the simulator say why in a
        STATUSTEXT of severity WARNING or worse, e.g. "Mission start failed: no mission loaded").
        """
        texts = _StatusTexts(self.conn, self.target_system)
        try:
            (tx,) = self.run([CommandRequest.of(command, *params)], timeouts=timeouts)
            if isinstance(tx.error, CommandDenied):
                reason = texts.reason(wait_s=_REASON_WAIT_S)
                if reason:
                    raise CommandDenied(tx.request.label, tx.error.result or "", reason)
        finally:
            texts.close()
        if tx.error is not None:
            raise tx.error
        assert tx.result is not None  # done and not failed means accepted
        return tx.result

    def _send_all(self, messages: list[Message]) -> None:
        for msg in messages:
            self.conn.send(msg)


#: how long to wait, after a refusal, for the STATUSTEXT that explains it (it may trail the ACK)
_REASON_WAIT_S = 0.2


class _StatusTexts:
    """Collects the vehicle's warnings (STATUSTEXT severity <= WARNING), chunked texts joined."""

    def __init__(self, conn: Connection, system_id: int) -> None:
        self._system_id = system_id
        self._joiner = StatusTextJoiner()
        self._lines: list[str] = []
        self._arrived = threading.Event()
        self._unsubscribe = conn.subscribe(self._on_text, {"STATUSTEXT"})

    def _on_text(self, msg: Message) -> None:
        if msg.get_srcSystem() == self._system_id and msg.severity <= mavlink.MAV_SEVERITY_WARNING:
            line = self._joiner.feed(msg)
            if line is not None:
                self._lines.append(line)
                self._arrived.set()

    def reason(self, wait_s: float) -> str:
        self._arrived.wait(wait_s)
        return "; ".join(self._lines)

    def close(self) -> None:
        self._unsubscribe()


class Commands:
    """The named vehicle commands, each waiting for its COMMAND_ACK (and, for a mode, the HEARTBEAT showing it)."""

    def __init__(
        self,
        conn: Connection,
        target_system: int,
        target_component: int = mavlink.MAV_COMP_ID_AUTOPILOT1,
        *,
        timeouts: CommandTimeouts = CommandTimeouts(),
    ) -> None:
        self.conn = conn
        self.target_system = target_system
        self.sender = CommandSender(conn, target_system, target_component, timeouts=timeouts)
        self.confirm_timeout_s = timeouts.confirm_timeout_s

    def arm(self) -> CommandResult:
        result = self.sender.send(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        self._confirm_heartbeat(result.command, lambda hb: _armed(hb), "vehicle still reports disarmed")
        return result

    def disarm(self, force: bool = False) -> CommandResult:
        """Disarm; ``force`` uses ArduPilot's 21196 so it works while moving or with failing checks."""
        result = self.sender.send(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, FORCE_ARM_DISARM if force else 0)
        self._confirm_heartbeat(result.command, lambda hb: not _armed(hb), "vehicle still reports armed")
        return result

    def set_mode(self, mode: str | RoverMode) -> CommandResult:
        """MAV_CMD_DO_SET_MODE with a Rover custom mode, then wait for a HEARTBEAT in that mode."""
        target = mode if isinstance(mode, RoverMode) else mode_from_name(mode)
        result = self.sender.send(
            mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, float(target.value)
        )
        self._confirm_heartbeat(
            f"{result.command} {target.name}", lambda hb: hb.custom_mode == target.value,
            "vehicle acknowledged but its HEARTBEAT still shows {mode}",
        )  # fmt: skip
        return result

    def start_mission(self, first_item: int = 0, last_item: int = 0) -> CommandResult:
        """MAV_CMD_MISSION_START (ArduPilot switches to AUTO); 0, 0 runs the whole mission."""
        return self.sender.send(mavlink.MAV_CMD_MISSION_START, first_item, last_item)

    def set_current(self, seq: int) -> CommandResult:
        """MAV_CMD_DO_SET_MISSION_CURRENT; then wait for MISSION_CURRENT to show ``seq``.

        A vehicle too old for the command (MAV_RESULT_UNSUPPORTED) gets the MISSION_SET_CURRENT message instead,
        re-sent until MISSION_CURRENT confirms it.
        """
        if seq < 0:
            raise ValueError(f"seq must be >= 0, got {seq}")
        try:
            result = self.sender.send(mavlink.MAV_CMD_DO_SET_MISSION_CURRENT, seq)
        except CommandUnsupported:
            return self._set_current_by_message(seq)
        if self._wait_mission_current(seq, self.confirm_timeout_s) is None:
            raise CommandError(result.command, f"acknowledged but MISSION_CURRENT did not show item {seq}")
        return result

    def _set_current_by_message(self, seq: int) -> CommandResult:
        timeouts = self.sender.timeouts
        started = time.monotonic()
        for attempt in range(1, timeouts.attempts + 1):
            self.conn.send(
                mavlink.MAVLink_mission_set_current_message(self.target_system, self.sender.target_component, seq)
            )
            if self._wait_mission_current(seq, timeouts.ack_timeout_s) is not None:
                return CommandResult("MISSION_SET_CURRENT", attempt, time.monotonic() - started)
        raise CommandTimeout("MISSION_SET_CURRENT", timeouts.attempts, time.monotonic() - started,
                             f"MISSION_CURRENT never showed item {seq}")  # fmt: skip

    def _wait_mission_current(self, seq: int, timeout_s: float) -> Message | None:
        return self.conn.wait_for(
            lambda m: m.get_srcSystem() == self.target_system and m.seq == seq, timeout_s, {"MISSION_CURRENT"}
        )

    def change_speed(self, speed_m_s: float) -> CommandResult:
        """MAV_CMD_DO_CHANGE_SPEED, ground speed (type 1), throttle unchanged (-1)."""
        if not (math.isfinite(speed_m_s) and speed_m_s > 0):
            raise ValueError(f"speed_m_s must be a positive number, got {speed_m_s}")
        return self.sender.send(mavlink.MAV_CMD_DO_CHANGE_SPEED, 1, speed_m_s, -1)

    def rtl(self) -> CommandResult:
        """MAV_CMD_NAV_RETURN_TO_LAUNCH (ArduPilot switches to RTL)."""
        return self.sender.send(mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH)

    def fence_enable(self, enable: bool) -> CommandResult:
        """MAV_CMD_DO_FENCE_ENABLE 1 (on) or 0 (off), every fence type. ArduPilot switches the fence without changing
        FENCE_ENABLE (a reboot goes back to it) and refuses to switch on a fence it does not have (FAILED)."""
        return self.sender.send(mavlink.MAV_CMD_DO_FENCE_ENABLE, 1 if enable else 0)

    def _confirm_heartbeat(self, what: str, ok: Callable[[Message], bool], complaint: str) -> None:
        """Wait for a HEARTBEAT from the flight controller for which ``ok`` holds; CommandError otherwise."""
        seen: list[Message] = []

        def check(hb: Message) -> bool:
            if hb.get_srcSystem() != self.target_system or hb.autopilot == mavlink.MAV_AUTOPILOT_INVALID:
                return False
            seen.append(hb)
            return ok(hb)

        if self.conn.wait_for(check, self.confirm_timeout_s, {"HEARTBEAT"}) is not None:
            return
        if seen:
            last = seen[-1]
            detail = complaint.format(mode=mode_name(last.custom_mode, last.type, last.autopilot))
        else:
            detail = f"no HEARTBEAT within {self.confirm_timeout_s:.1f} s to confirm it"
        raise CommandError(what, detail)


def _armed(hb: Message) -> bool:
    return bool(hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)


__all__ = [
    "FORCE_ARM_DISARM",
    "CommandRequest",
    "CommandResult",
    "CommandSender",
    "CommandTimeouts",
    "CommandTransaction",
    "Commands",
    "TransactionState",
    "command_label",
]
