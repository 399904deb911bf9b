"""Vehicle parameters over the MAVLink parameter protocol (mavlink.io/en/services/parameter.html): read one, set one
(confirmed by the vehicle's PARAM_VALUE echo), fetch the whole table; with retries, and errors naming the parameter.

- Read: PARAM_REQUEST_READ (by name) until a PARAM_VALUE with that name arrives, resent every
  ``ParamTimeouts.resend_s`` (never within two round trips of the link: ``ParamTimeouts.fitted``); after
  ``attempts`` sends, ParamTimeout (the vehicle may not have the parameter:
  ArduPilot ignores reads of unknown names).
- Set: PARAM_SET until a PARAM_VALUE with that name arrives. The vehicle answers with the value it now holds, the
  old one when it refused: equal to the request (as float32, the wire's type) is success, anything else
  ParamRejected naming the value kept and the vehicle's STATUSTEXT reason when it gave one.
- Fetch all: PARAM_REQUEST_LIST; the PARAM_VALUEs arrive in any order carrying ``param_index`` and
  ``param_count``. When the stream goes quiet the missing indices are asked for with PARAM_REQUEST_READ by index (a
  small window in flight), until none is missing; ParamTimeout naming how many are missing when the vehicle stops
  answering.

Values travel as float-cast values (MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT, as ArduPilot); the byte-wise encoding of
PX4 is not supported. The protocol logic is in pure state machines (``ParamRead``, ``ParamSet``, ``ParamFetch``:
``start(now)``, ``on_message(msg, now)``, ``on_tick(now)`` return the messages to send), tested with a fake clock;
``ParamClient`` drives them over a ``gcs.connection.Connection``. It does not hold the connection's send path, so an
emergency stop is never queued behind it.
"""

from __future__ import annotations

import math
import struct
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any, TypeVar

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.connection import Connection, Message, text_field
from gcs.driver import ProgressCallback, drive
from gcs.errors import ParamError, ParamRejected, ParamTimeout
from gcs.statustext import StatusTextJoiner

#: MAVLink's limit on a parameter name (PARAM_VALUE.param_id is char[16])
MAX_NAME_LENGTH = 16
#: more parameters than any autopilot has (ArduPilot: under 2000); a larger param_count is refused, not fetched
MAX_PARAM_COUNT = 10_000

_TYPES = frozenset({"PARAM_VALUE", "STATUSTEXT"})


@dataclass(frozen=True)
class ParamTimeouts:
    """Retry policy: a request is resent every ``resend_s`` and given up after ``attempts`` sends without an answer
    (for a fetch: without a new value). ``quiet_s``: how long a fetch lets the list stream pause before it asks for
    the missing indices."""

    resend_s: float = 0.5
    attempts: int = 5
    quiet_s: float = 0.2
    window: int = 8  # missing indices re-requested at once during a fetch
    fetch_total_s: float = 60.0  # a whole-table fetch ends by then, however the vehicle keeps it busy

    def __post_init__(self) -> None:
        for name in ("resend_s", "quiet_s", "fetch_total_s"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ValueError(f"ParamTimeouts.{name} must be a positive number of seconds, got {value!r}")
        for name in ("attempts", "window"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ValueError(f"ParamTimeouts.{name} must be an integer >= 1, got {value!r}")

    @property
    def give_up_s(self) -> float:
        return self.resend_s * self.attempts

    def fitted(self, rtt_s: float | None) -> ParamTimeouts:
        """These timeouts on a link whose round trip is ``rtt_s`` (None: unknown, unchanged): a request is not
        resent before ``LINK_RESEND_RTTS`` round trips (its answer may still be on the way: a resend then only
        doubles the traffic), nor a fetch's stream taken for quiet within one round trip; the give-up times
        grow with them (``attempts`` sends)."""
        if rtt_s is None or not (math.isfinite(rtt_s) and rtt_s > 0):
            return self
        resend_s, quiet_s = max(self.resend_s, LINK_RESEND_RTTS * rtt_s), max(self.quiet_s, rtt_s)
        if (resend_s, quiet_s) == (self.resend_s, self.quiet_s):
            return self
        return replace(self, resend_s=resend_s, quiet_s=quiet_s)


#: a parameter request is resent after at least this many round trips of the link
LINK_RESEND_RTTS = 2.0
#: weight of a new round-trip sample in ParamClient's smoothed figure (RFC 6298's alpha)
RTT_GAIN = 0.125


@dataclass(frozen=True)
class ParamValue:
    """One parameter as the vehicle reported it. ``type`` is the MAV_PARAM_TYPE name (e.g. 'MAV_PARAM_TYPE_INT8')."""

    name: str
    value: float
    type: str
    index: int
    count: int

    @classmethod
    def from_message(cls, msg: Message) -> ParamValue:
        entry = mavlink.enums["MAV_PARAM_TYPE"].get(msg.param_type)
        type_name = entry.name if entry is not None else f"MAV_PARAM_TYPE {msg.param_type}"
        return cls(param_name(msg.param_id), float(msg.param_value), type_name, msg.param_index, msg.param_count)

    @property
    def is_integer(self) -> bool:
        return "INT" in self.type

    @property
    def problem(self) -> str | None:
        """Why this value from the vehicle must not be shown or written as a value (NaN, infinite, a name MAVLink
        cannot carry); None if it is fine."""
        if not math.isfinite(self.value):
            return f"value {self.value!r} is not a finite number"
        if not self.name or not (self.name.isascii() and self.name.isprintable()):
            return f"name {self.name!r} is not 1..{MAX_NAME_LENGTH} printable ASCII characters"
        return None


def param_name(param_id: str | bytes) -> str:
    """PARAM_VALUE.param_id as text (NUL padding removed)."""
    return text_field(param_id)


def check_name(name: str) -> str:
    """``name`` if MAVLink can carry it (1..16 printable ASCII characters); ValueError naming it otherwise."""
    if not isinstance(name, str) or not name:
        raise ValueError(f"parameter name must be a non-empty string, got {name!r}")
    if len(name) > MAX_NAME_LENGTH or not (name.isascii() and name.isprintable()):
        raise ValueError(f"parameter name {name!r} must be 1..{MAX_NAME_LENGTH} printable ASCII characters")
    return name


def _float32(value: float) -> float:
    return struct.unpack("<f", struct.pack("<f", value))[0]


class _ParamTransaction:
    """Shared bookkeeping: the target, the resend timer, the outcome."""

    def __init__(self, target_system: int, target_component: int, timeouts: ParamTimeouts) -> None:
        self.target_system = target_system
        self.target_component = target_component
        self.timeouts = timeouts
        self.deadline: float | None = None
        self.error: ParamError | None = None
        self.sends = 0
        self._started_s = 0.0
        self._done = False

    @property
    def done(self) -> bool:
        return self._done

    @property
    def running(self) -> bool:
        return not self._done

    def cancel(self, now: float) -> list[Message]:
        """Stop waiting (nothing to tell the vehicle: the parameter protocol has no transaction to end)."""
        if not self._done:
            self._finish(ParamError(getattr(self, "name", None), "cancelled by the caller"))
        return []

    def _finish(self, error: ParamError | None = None) -> None:
        self._done, self.error, self.deadline = True, error, None

    def from_target(self, msg: Message) -> bool:
        return msg.get_srcSystem() == self.target_system and (
            self.target_component == 0 or msg.get_srcComponent() == self.target_component
        )


class _OneParam(_ParamTransaction):
    """One request about one parameter, resent every ``resend_s`` until a PARAM_VALUE answers it."""

    request_type = ""  # the message's name, for the timeout text
    unanswered = ""  # what a timeout means, for its text

    def __init__(self, name: str, target_system: int, target_component: int, timeouts: ParamTimeouts) -> None:
        super().__init__(target_system, target_component, timeouts)
        self.name = check_name(name)
        self.result: ParamValue | None = None

    def start(self, now: float) -> list[Message]:
        self._started_s = now
        return self._send(now)

    def on_tick(self, now: float) -> list[Message]:
        if self.done or self.deadline is None or now < self.deadline:
            return []
        if self.sends >= self.timeouts.attempts:
            waited = f"{self.sends} {self.request_type} in {now - self._started_s:.1f} s"
            self._finish(ParamTimeout(self.name, f"no PARAM_VALUE after {waited}{self.unanswered}"))
            return []
        return self._send(now)

    def _send(self, now: float) -> list[Message]:
        self.sends += 1
        self.deadline = now + self.timeouts.resend_s
        return [self._request()]

    def _request(self) -> Message:
        raise NotImplementedError

    def _answer(self, msg: Message) -> ParamValue | None:
        """The PARAM_VALUE for our name from our vehicle, or None."""
        if msg.get_type() != "PARAM_VALUE" or not self.from_target(msg) or param_name(msg.param_id) != self.name:
            return None
        return ParamValue.from_message(msg)


class ParamRead(_OneParam):
    """PARAM_REQUEST_READ by name until its PARAM_VALUE arrives (``result``)."""

    request_type = "PARAM_REQUEST_READ"
    unanswered = " (does the vehicle have it?)"

    def __init__(
        self, name: str, *, target_system: int, target_component: int = 1, timeouts: ParamTimeouts = ParamTimeouts()
    ) -> None:
        super().__init__(name, target_system, target_component, timeouts)

    def on_message(self, msg: Message, now: float) -> list[Message]:
        if not self.done and (answer := self._answer(msg)) is not None:
            self.result = answer
            self._finish()
        return []

    def _request(self) -> Message:
        return mavlink.MAVLink_param_request_read_message(
            self.target_system, self.target_component, self.name.encode("ascii"), -1
        )


class ParamSet(_OneParam):
    """PARAM_SET until the vehicle's PARAM_VALUE for the name arrives; accepted when it holds the value sent."""

    request_type = "PARAM_SET"
    unanswered = ": the value is unknown"

    def __init__(
        self,
        name: str,
        value: float,
        *,
        param_type: int = mavlink.MAV_PARAM_TYPE_REAL32,
        target_system: int,
        target_component: int = 1,
        timeouts: ParamTimeouts = ParamTimeouts(),
    ) -> None:
        super().__init__(name, target_system, target_component, timeouts)
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
            raise ValueError(f"{name}: value must be a finite number, got {value!r}")
        self.value = float(value)
        self.param_type = param_type
        self.reason: str | None = None  # the vehicle's STATUSTEXT about this parameter, if any
        self._joiner = StatusTextJoiner()

    def on_message(self, msg: Message, now: float) -> list[Message]:
        if self.done:
            return []
        if msg.get_type() == "STATUSTEXT" and self.from_target(msg):
            line = self._joiner.feed(msg)
            if line is not None and self.name in line:
                self.reason = line
        elif (held := self._answer(msg)) is not None:
            self.result = held
            if _float32(held.value) == _float32(self.value):
                self._finish()
            else:
                why = f": {self.reason}" if self.reason else ""
                text = f"vehicle kept {held.value:g} instead of {self.value:g}{why}"
                self._finish(ParamRejected(self.name, text, value=held.value))
        return []

    def _request(self) -> Message:
        return mavlink.MAVLink_param_set_message(
            self.target_system, self.target_component, self.name.encode("ascii"), self.value, self.param_type
        )


class ParamFetch(_ParamTransaction):
    """The whole table: PARAM_REQUEST_LIST, then PARAM_REQUEST_READ by index for what the stream missed.

    ``values`` maps index -> ParamValue as they arrive; ``result`` (name -> ParamValue, in index order) once every
    index of ``count`` is in. Bounded whatever the vehicle does: a count above ``MAX_PARAM_COUNT`` is refused at
    once, and the fetch ends with ParamTimeout after ``timeouts.fetch_total_s`` even while new values keep coming.
    """

    def __init__(
        self, *, target_system: int, target_component: int = 1, timeouts: ParamTimeouts = ParamTimeouts()
    ) -> None:
        super().__init__(target_system, target_component, timeouts)
        self.count: int | None = None
        self.values: dict[int, ParamValue] = {}
        self.result: dict[str, ParamValue] | None = None
        self.re_requests = 0
        self._last_progress_s = 0.0
        self._asked: list[int] = []  # indices re-requested in the current round

    @property
    def progress(self) -> tuple[int, int] | None:
        return None if self.count is None else (len(self.values), self.count)

    def missing(self) -> list[int]:
        return [] if self.count is None else [i for i in range(self.count) if i not in self.values]

    def start(self, now: float) -> list[Message]:
        self._started_s = self._last_progress_s = now
        self.sends = 1
        self.deadline = now + min(self.timeouts.resend_s, self.timeouts.give_up_s)
        return [mavlink.MAVLink_param_request_list_message(self.target_system, self.target_component)]

    def on_message(self, msg: Message, now: float) -> list[Message]:
        if self.done or msg.get_type() != "PARAM_VALUE" or not self.from_target(msg):
            return []
        value = ParamValue.from_message(msg)
        if self.count is None and value.count > MAX_PARAM_COUNT:
            self._finish(ParamError(None, f"the vehicle announces {value.count} parameters, more than the "
                                    f"{MAX_PARAM_COUNT} any autopilot has: not fetching them"))  # fmt: skip
            return []
        if self.count is None and value.count > 0:
            self.count = value.count
        if self.count is None or value.count != self.count or not 0 <= value.index < self.count:
            return []  # e.g. the broadcast echo of a set (index may be -1 / 65535)
        if value.index not in self.values:
            self.values[value.index] = value
            self._last_progress_s = now
            self.sends = 0
            self.deadline = now + min(self.timeouts.quiet_s, self.timeouts.give_up_s)
        if not self.missing():
            ordered = sorted(self.values.items())
            self.result = {v.name: v for _i, v in ordered}
            self._finish()
        return []

    def on_tick(self, now: float) -> list[Message]:
        if self.done:
            return []
        if now - self._started_s >= self.timeouts.fetch_total_s:
            got = f"{len(self.values)} of {self.count}" if self.count is not None else "no"
            self._finish(ParamTimeout(None, f"fetched {got} parameters in {now - self._started_s:.1f} s, the "
                                      f"overall bound (fetch_total_s): gave up"))  # fmt: skip
            return []
        if self.deadline is None or now < self.deadline:
            return []
        if now - self._last_progress_s >= self.timeouts.give_up_s:
            if self.count is None:
                reason = f"no PARAM_VALUE after {self.sends} PARAM_REQUEST_LIST in {now - self._started_s:.1f} s"
            else:
                reason = (
                    f"{len(self.missing())} of {self.count} parameters still missing after "
                    f"{now - self._started_s:.1f} s (the vehicle stopped answering)"
                )
            self._finish(ParamTimeout(None, reason))
            return []
        self.deadline = min(now + self.timeouts.resend_s, self._last_progress_s + self.timeouts.give_up_s,
                            self._started_s + self.timeouts.fetch_total_s)  # fmt: skip
        self.sends += 1
        if self.count is None:
            return [mavlink.MAVLink_param_request_list_message(self.target_system, self.target_component)]
        asked = self.missing()[: self.timeouts.window]
        self.re_requests += len(asked)
        return [
            mavlink.MAVLink_param_request_read_message(self.target_system, self.target_component, b"", index)
            for index in asked
        ]


_Tx = TypeVar("_Tx", ParamRead, ParamSet, ParamFetch)  # each a gcs.driver.Machine


class ParamClient:
    """Parameters of one vehicle over ``conn``. Calls block until done (bounded by ``timeouts``); thread-safe."""

    def __init__(
        self,
        conn: Connection,
        target_system: int,
        target_component: int = 1,
        *,
        timeouts: ParamTimeouts = ParamTimeouts(),
        clock: Callable[[], float] = time.monotonic,
        link_rtt_s: Callable[[], float | None] | None = None,
    ) -> None:
        """``link_rtt_s`` gives the link's round trip measured elsewhere (s; None: not known). Each request's
        timeouts fit the longer of it and the round trip of this client's own answered requests (each timed from
        its only send: Karn's rule), so a slow radio is not flooded with resends (``ParamTimeouts.fitted``)."""
        if not isinstance(target_system, int) or not 1 <= target_system <= 255:
            raise ValueError(f"target_system must be 1..255, got {target_system!r}")
        self.conn = conn
        self.target_system = target_system
        self.target_component = target_component
        self.timeouts = timeouts
        self.clock = clock
        self.link_rtt_s = link_rtt_s
        self.srtt_s: float | None = None  # smoothed round trip of this client's answered requests
        self._types: dict[str, int] = {}  # MAV_PARAM_TYPE per name, learned from PARAM_VALUEs

    def read(self, name: str) -> ParamValue:
        """The vehicle's current value of ``name``; ParamTimeout if it never answers."""
        tx = self._run(ParamRead(name, **self._target()))
        assert tx.result is not None
        return tx.result

    def get(self, name: str) -> float:
        return self.read(name).value

    def set(self, name: str, value: float) -> ParamValue:
        """Set ``name`` and return what the vehicle now holds; ParamRejected (with the vehicle's reason) if it kept
        another value, ParamTimeout if it never answered (the value is then unknown)."""
        param_type = self._types.get(name, mavlink.MAV_PARAM_TYPE_REAL32)
        tx = self._run(ParamSet(name, value, param_type=param_type, **self._target()))
        assert tx.result is not None
        return tx.result

    def fetch_all(self, progress: ProgressCallback | None = None) -> dict[str, ParamValue]:
        """Every parameter, by name in index order; ParamTimeout naming how many are missing if it cannot finish."""
        tx = self._run(ParamFetch(**self._target()), progress)
        assert tx.result is not None
        return tx.result

    def _target(self) -> dict[str, Any]:
        return {
            "target_system": self.target_system,
            "target_component": self.target_component,
            "timeouts": self.timeouts.fitted(self.round_trip_s()),
        }

    def round_trip_s(self) -> float | None:
        """The round trip the timeouts fit: the longer of the link's (``link_rtt_s``) and our requests'."""
        link = self.link_rtt_s() if self.link_rtt_s is not None else None
        known = [rtt for rtt in (link, self.srtt_s) if rtt is not None and math.isfinite(rtt) and rtt > 0]
        return max(known) if known else None

    def _sample(self, rtt_s: float) -> None:
        self.srtt_s = rtt_s if self.srtt_s is None else (1 - RTT_GAIN) * self.srtt_s + RTT_GAIN * rtt_s

    def _run(self, tx: _Tx, progress: ProgressCallback | None = None) -> _Tx:
        def accept(msg: Message) -> bool:
            if not tx.from_target(msg):
                return False
            if msg.get_type() == "PARAM_VALUE":
                self._types[param_name(msg.param_id)] = msg.param_type
            return True

        started = self.clock()
        drive(self.conn, tx, types=_TYPES, accept=accept, clock=self.clock, progress=progress)
        if tx.error is not None:
            raise tx.error
        if isinstance(tx, _OneParam) and tx.sends == 1:  # answered its only send: an unambiguous round trip
            self._sample(self.clock() - started)
        return tx


__all__ = [
    "LINK_RESEND_RTTS",
    "MAX_NAME_LENGTH",
    "MAX_PARAM_COUNT",
    "ParamClient",
    "ParamFetch",
    "ParamRead",
    "ParamSet",
    "ParamTimeouts",
    "ParamValue",
    "check_name",
    "param_name",
]
