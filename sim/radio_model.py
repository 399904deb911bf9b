"""A SiK telemetry radio pair (3DR / RFD900 / Holybro) as a pure model: frames in, what arrives when out.

No sockets and no clock of its own: ``submit(direction, frame, now)`` hands a frame to the sending radio,
``poll(now)`` returns what has come out of the far radio's serial port by ``now``; the caller passes the time (the
simulator's link passes the wall clock, as the peers' timers run on it). Everything random comes from one seeded
``random.Random``, so a run is repeatable.

What it models, per direction (``UP``: shore radio -> boat radio, ``DOWN``: boat -> shore):

- a transmit buffer (``buffer_bytes``, 2 KB by default) that drops a whole frame when it does not fit;
- air time: radio packets of at most ``packet_bytes`` (252) at ``usable`` (90 %, no ECC) of the air rate
  (64 kbit/s), in time-division windows of ``window_ms`` (131 ms) that alternate between the two radios; a radio with
  nothing to send yields its window to the other (both directions share the one channel);
- the receiving radio's serial port (57.6 kbit/s, 10 bits a byte): a radio does not start a packet while the far
  serial port is still more than a packet behind, so no direction ever carries more than the serial rate;
- ``latency_ms`` more one way (the host's and the radios' buffering, a long path);
- packet loss in bursts (Gilbert-Elliott: a good state that loses nothing and a bad state that loses every packet,
  mean loss ``loss``, mean burst ``burst`` packets) plus a fade with distance from home: the signal falls with the
  log of the range (path-loss exponent 2.5) and reaches the receiver's sensitivity at ``range_m``, where half the
  packets are lost. A packet lost corrupts every frame with bytes in it;
- RADIO_STATUS as the shore radio injects it into its serial output about once a second: rssi and remrssi (SiK's
  raw units, dBm = raw / 1.9 - 127), txbuf (the shore radio's free buffer, %), noise, remnoise, rxerrors (packets
  the shore radio lost) and fixed (0: no ECC).
"""

from __future__ import annotations

import heapq
import math
import random
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field, fields

UP = "up"  # shore -> boat
DOWN = "down"  # boat -> shore
DIRECTIONS = (UP, DOWN)

SERIAL_BITS_PER_BYTE = 10  # 8N1
SENSITIVITY_DBM = -105.0  # a SiK receiver at 64 kbit/s air rate
NOISE_DBM = -118.0
PATH_LOSS_EXPONENT = 2.5
FADE_SPREAD_DB = 2.0  # packet loss rises from ~1 % at +9 dB of margin to 50 % at 0 and ~99 % at -9 dB
MIN_PACKET_BYTES = 16  # a radio does not start a packet shorter than this at the end of its window


@dataclass(frozen=True)
class RadioParams:
    """The radio pair's settings (the option names of ``radio=sik:NAME=VALUE,...``)."""

    serial_baud: int = 57600
    air_kbps: float = 64.0
    usable: float = 0.9
    packet_bytes: int = 252
    window_ms: float = 131.0
    buffer_bytes: int = 2048
    latency_ms: float = 0.0
    loss: float = 0.0
    burst: float = 3.0
    range_m: float = 2000.0
    status_s: float = 1.0
    seed: int = 1


# name: (lowest, highest) accepted
_BOUNDS: dict[str, tuple[float, float]] = {
    "serial_baud": (1200, 1_000_000), "air_kbps": (2.0, 250.0), "usable": (0.1, 1.0), "packet_bytes": (16, 252),
    "window_ms": (10.0, 1000.0), "buffer_bytes": (256, 1 << 20), "latency_ms": (0.0, 10_000.0), "loss": (0.0, 0.99),
    "burst": (1.0, 1000.0), "range_m": (10.0, 1e6), "status_s": (0.1, 60.0), "seed": (0, 2**63 - 1),
}  # fmt: skip


def parse_radio(text: str) -> RadioParams:
    """``sik`` or ``sik:NAME=VALUE,NAME=VALUE`` (see ``RadioParams``); ValueError naming the bad option."""
    model, sep, rest = text.strip().partition(":")
    if model != "sik":
        raise ValueError(f"radio {text!r}: unknown radio model {model!r}; expected 'sik' or 'sik:NAME=VALUE,...'")
    types = {f.name: f.type for f in fields(RadioParams)}
    values: dict[str, int | float] = {}
    for option in rest.split(",") if sep else ():
        name, eq, value_text = (part.strip() for part in option.partition("="))
        if name not in types:
            raise ValueError(f"radio {text!r}: unknown option {name!r}; expected one of {', '.join(types)}")
        if not eq or not value_text:
            raise ValueError(f"radio {text!r}: option {name!r} needs a value ({name}=VALUE)")
        if name in values:
            raise ValueError(f"radio {text!r}: option {name!r} is given twice")
        lo, hi = _BOUNDS[name]
        integer = types[name] == "int"
        try:
            value: int | float = int(value_text) if integer else float(value_text)
        except ValueError:
            kind = "an integer" if integer else "a number"
            raise ValueError(f"radio {text!r}: {name}={value_text!r} is not {kind}") from None
        if not (math.isfinite(value) and lo <= value <= hi):
            raise ValueError(f"radio {text!r}: {name}={value_text} is not in {lo:g}..{hi:g}")
        values[name] = value
    return RadioParams(**values)  # type: ignore[arg-type]  # values holds floats, checked per field above


@dataclass(frozen=True)
class RadioStatus:
    """The fields of MAVLink RADIO_STATUS as SiK fills them."""

    rssi: int
    remrssi: int
    txbuf: int
    noise: int
    remnoise: int
    rxerrors: int
    fixed: int


@dataclass(frozen=True)
class Delivery:
    """What came out of a radio's serial port at ``at``: a frame (``direction`` it travelled) or a RADIO_STATUS."""

    direction: str
    at: float
    data: bytes = b""
    status: RadioStatus | None = None


@dataclass
class _Frame:
    data: bytes
    sent: int = 0  # bytes of it already on the air
    corrupt: bool = False


@dataclass
class DirectionStats:
    accepted: int = 0  # frames into the transmit buffer
    dropped: int = 0  # frames that did not fit
    delivered: int = 0  # frames out of the far serial port intact
    corrupted: int = 0  # frames a lost packet spoiled
    packets: int = 0
    lost_packets: int = 0
    delivered_bytes: int = 0

    def summary(self) -> str:
        """One line: ``frames=N lost=M (P %) dropped=D corrupted=C``; lost = dropped + corrupted of the frames
        handed to the radio (``sim`` prints it per direction on exit)."""
        frames, lost = self.accepted + self.dropped, self.dropped + self.corrupted
        share = 100.0 * lost / frames if frames else 0.0
        return f"frames={frames} lost={lost} ({share:.1f} %) dropped={self.dropped} corrupted={self.corrupted}"


@dataclass
class _Direction:
    queue: deque[_Frame] = field(default_factory=deque)
    queued_bytes: int = 0  # not yet on the air
    serial_free_at: float = 0.0  # when the receiving radio's serial port has written out all it was given
    bad: bool = False  # Gilbert-Elliott state
    stats: DirectionStats = field(default_factory=DirectionStats)


def signal_dbm(distance_m: float, range_m: float) -> float:
    """Received signal at ``distance_m``: the sensitivity at ``range_m``, 25 dB more for every tenth of it."""
    return SENSITIVITY_DBM + 10.0 * PATH_LOSS_EXPONENT * math.log10(range_m / max(distance_m, 1.0))


def sik_raw(dbm: float) -> int:
    """SiK's RSSI/noise units (0..255, dBm = raw / 1.9 - 127)."""
    return max(0, min(255, round((dbm + 127.0) * 1.9)))


class SikRadioPair:
    """Two SiK radios, shore and boat (see the module doc). ``distance_m()``: the boat's distance from home."""

    def __init__(self, params: RadioParams, now: float, distance_m: Callable[[], float] = lambda: 0.0) -> None:
        self.params = params
        self.distance_m = distance_m
        self._rng = random.Random(params.seed)
        self._dirs = {d: _Direction() for d in DIRECTIONS}
        self._t = now  # the air: how far the channel has been worked out
        self._next_status = now + params.status_s
        self._out: list[tuple[float, int, Delivery]] = []
        self._count = 0
        self._air_bytes_s = params.air_kbps * 1000.0 * params.usable / 8.0
        self._packet_air_s = params.packet_bytes / self._air_bytes_s
        self._byte_serial_s = SERIAL_BITS_PER_BYTE / params.serial_baud
        self._window_s = params.window_ms / 1000.0
        # Gilbert-Elliott transitions: mean burst 1 / p_bg packets, bad a ``loss`` share of the time
        self._p_bg = 1.0 / params.burst
        self._p_gb = params.loss * self._p_bg / (1.0 - params.loss)

    def stats(self, direction: str) -> DirectionStats:
        return self._dirs[direction].stats

    def free_percent(self, direction: str) -> int:
        """Free share of ``direction``'s transmit buffer (RADIO_STATUS txbuf for ``UP``)."""
        used = self._dirs[direction].queued_bytes
        return max(0, min(100, round(100.0 * (1.0 - used / self.params.buffer_bytes))))

    def submit(self, direction: str, data: bytes, now: float) -> bool:
        """Hand ``data`` (one frame) to the radio sending ``direction``; False if its buffer had no room."""
        self._advance(now)
        d = self._dirs[direction]
        if not data:
            return True
        if d.queued_bytes + len(data) > self.params.buffer_bytes:
            d.stats.dropped += 1
            return False
        d.queue.append(_Frame(bytes(data)))
        d.queued_bytes += len(data)
        d.stats.accepted += 1
        return True

    def poll(self, now: float) -> list[Delivery]:
        """Everything out of either radio's serial port by ``now``, in time order."""
        self._advance(now)
        out = []
        while self._out and self._out[0][0] <= now:
            out.append(heapq.heappop(self._out)[2])
        return out

    def next_event(self) -> float | None:
        """When the next delivery is due (None: nothing in flight)."""
        return self._out[0][0] if self._out else None

    # --- the channel ----------------------------------------------------------------------------------------
    def _advance(self, now: float) -> None:
        for _ in range(1_000_000):  # bounded: each turn moves the air time on by a packet or to an event
            if not self._step(now):
                break
        while self._next_status <= now:
            self._emit(DOWN, self._next_status, status=self._status())
            self._next_status += self.params.status_s

    def _step(self, now: float) -> bool:
        """Start the next packet if one is due by ``now``; False when the air is worked out up to ``now``."""
        busy = [name for name in DIRECTIONS if self._dirs[name].queue]
        if not busy:
            self._t = max(self._t, now)
            return False
        t = self._t
        if t > now:
            return False
        index = math.floor(t / self._window_s)
        owner = DIRECTIONS[index % 2]
        order = [owner] + [name for name in DIRECTIONS if name != owner]
        # a radio may start a packet once the far serial port will have written out the previous one by its end
        can_start = {name: self._dirs[name].serial_free_at - self._packet_air_s for name in busy}
        ready = [name for name in order if name in busy and can_start[name] <= t + 1e-9]
        if not ready:  # the far serial ports are behind: wait until one can take a packet
            self._t = max(min(can_start.values()), t + 1e-9)
            return True
        window_end = (index + 1) * self._window_s
        room = int((window_end - t) * self._air_bytes_s)
        if room < MIN_PACKET_BYTES:
            self._t = window_end + 1e-9
            return True
        name = ready[0]
        d = self._dirs[name]
        size = min(self.params.packet_bytes, d.queued_bytes, room)
        arrival = t + size / self._air_bytes_s
        lost = self._packet_lost(d)
        d.stats.packets += 1
        d.stats.lost_packets += lost
        d.queued_bytes -= size
        left = size
        while left > 0 and d.queue:
            frame = d.queue[0]
            n = min(len(frame.data) - frame.sent, left)
            frame.sent += n
            left -= n
            frame.corrupt = frame.corrupt or lost
            if frame.sent == len(frame.data):
                d.queue.popleft()
                if frame.corrupt:
                    d.stats.corrupted += 1
                else:
                    self._serial_out(name, frame.data, arrival)
        self._t = arrival
        return True

    def _serial_out(self, name: str, data: bytes, arrival: float) -> None:
        d = self._dirs[name]
        d.serial_free_at = max(arrival, d.serial_free_at) + len(data) * self._byte_serial_s
        d.stats.delivered += 1
        d.stats.delivered_bytes += len(data)
        self._emit(name, d.serial_free_at + self.params.latency_ms / 1000.0, data=data)

    def _emit(self, name: str, at: float, data: bytes = b"", status: RadioStatus | None = None) -> None:
        self._count += 1
        heapq.heappush(self._out, (at, self._count, Delivery(name, at, data, status)))

    def _packet_lost(self, d: _Direction) -> bool:
        if d.bad:
            d.bad = self._rng.random() >= self._p_bg
        else:
            d.bad = self._rng.random() < self._p_gb
        return d.bad or self._rng.random() < self.fade_loss()

    # --- signal ---------------------------------------------------------------------------------------------
    def margin_db(self) -> float:
        """Signal above the receiver's sensitivity at the boat's distance now."""
        return signal_dbm(self.distance_m(), self.params.range_m) - SENSITIVITY_DBM

    def fade_loss(self) -> float:
        """Share of packets the fade with range loses now."""
        return 1.0 / (1.0 + math.exp(min(self.margin_db() / FADE_SPREAD_DB, 700.0)))

    def _status(self) -> RadioStatus:
        signal = signal_dbm(self.distance_m(), self.params.range_m)

        def raw(dbm: float) -> int:  # each radio's own reading, a couple of units apart
            return max(0, min(255, sik_raw(dbm) + self._rng.randint(-2, 2)))

        return RadioStatus(
            rssi=raw(signal), remrssi=raw(signal), txbuf=self.free_percent(UP), noise=raw(NOISE_DBM),
            remnoise=raw(NOISE_DBM), rxerrors=self._dirs[DOWN].stats.lost_packets & 0xFFFF, fixed=0,
        )
