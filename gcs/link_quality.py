"""How well a link carries MAVLink, as pure computation: frames in (with the caller's clock), figures out.

No sockets, threads or clock of its own (``gcs.link_monitor`` feeds it from a connection):

- **loss** from MAVLink sequence numbers. Every sender (system, component) numbers its frames 0..255 and wraps;
  a frame ``d = (seq - last) mod 256`` ahead means ``d - 1`` frames lost in between. A frame that is 128 or more
  behind (``d >= 128``) within ``reorder_s`` of the last one is a late (reordered) or repeated frame: it takes
  back one loss instead of counting 255 of them. After a silence longer than ``reorder_s`` a large ``d`` is a real
  jump (a burst of losses), and after ``gap_s`` without a frame the sender starts afresh: what was lost during a
  silence cannot be counted from 8 bits (the link-lost alarm says that). Loss is the share lost over the last
  ``window_s``, in one-second buckets, over every sender of the system (the radio's own RADIO_STATUS excluded:
  the local radio injects it, it never crosses the air).
- **latency**: the round trip of TIMESYNC, each answer timed against the request it echoes (its ``ts1``), so a
  late answer is never timed from a newer request; the median of the answers in the last ``window_s``.
- **radio**: the local SiK radio's RADIO_STATUS (rssi, remrssi, noise, remnoise in SiK units, dBm = raw / 1.9 -
  127; txbuf its free transmit buffer in percent; rxerrors), kept for ``radio_stale_s`` (it sends about 1 Hz).

``LinkQuality.warnings()`` names what is going wrong *before* the link is lost: loss above ``LOSS_WARN_PERCENT``,
a fade margin (signal over noise) below ``FADE_MARGIN_WARN_DB`` at either radio, the radio's buffer nearly full,
a round trip over ``LATENCY_WARN_MS``.
"""

from __future__ import annotations

import math
import statistics
from collections import deque
from dataclasses import asdict, dataclass

SEQ_MODULO = 256
#: the share of frames lost over the window above which the crew is warned (the link still works, but barely)
LOSS_WARN_PERCENT = 20.0
#: signal over noise below which a SiK link is near its floor: ~13 dB over the noise is the receiver's sensitivity
#: at 64 kbit/s air rate, where half the packets are lost; 20 dB still loses a few per cent
FADE_MARGIN_WARN_DB = 20.0
#: the local radio's free transmit buffer (%) below which it is about to drop frames (MAVProxy slows at 50 %)
TXBUF_WARN_PERCENT = 30
LATENCY_WARN_MS = 1500.0
SIK_RAW_PER_DB = 1.9  # SiK's RSSI units: dBm = raw / 1.9 - 127
SIK_RAW_OFFSET_DBM = -127.0


def sik_dbm(raw: int) -> float:
    """A SiK RSSI/noise reading in dBm."""
    return raw / SIK_RAW_PER_DB + SIK_RAW_OFFSET_DBM


@dataclass
class _Sender:
    last_seq: int
    last_at: float


@dataclass
class _Bucket:
    second: int
    received: int = 0
    lost: int = 0


class SequenceLoss:
    """Frame loss of one system's senders from their sequence numbers (see the module doc)."""

    def __init__(self, window_s: float = 10.0, reorder_s: float = 0.5, gap_s: float = 3.0) -> None:
        if not (window_s >= 1.0 and 0.0 < reorder_s <= gap_s):
            raise ValueError(f"need window_s >= 1 and 0 < reorder_s <= gap_s, got {window_s}, {reorder_s}, {gap_s}")
        self.window_s, self.reorder_s, self.gap_s = window_s, reorder_s, gap_s
        self._senders: dict[tuple[int, int], _Sender] = {}
        self._buckets: deque[_Bucket] = deque()
        self.received = 0  # since the start, every sender
        self.lost = 0

    def feed(self, sender: tuple[int, int], seq: int, now: float) -> None:
        """One frame from ``sender`` (system, component) with sequence number ``seq`` (0..255) at ``now``."""
        if not 0 <= seq < SEQ_MODULO:
            raise ValueError(f"seq must be 0..255, got {seq}")
        state = self._senders.get(sender)
        lost = 0
        if state is not None and now - state.last_at <= self.gap_s:
            ahead = (seq - state.last_seq) % SEQ_MODULO
            if ahead == 0:
                return  # the same frame twice (a duplicating path): neither received nor lost
            if ahead >= SEQ_MODULO // 2 and now - state.last_at <= self.reorder_s:
                self._count(now, 1, -1)  # a late frame: one of those counted lost has come after all
                return
            lost = ahead - 1
        self._senders[sender] = _Sender(seq, now)
        self._count(now, 1, lost)

    def _count(self, now: float, received: int, lost: int) -> None:
        second = int(now // 1.0)
        if not self._buckets or self._buckets[-1].second != second:
            self._buckets.append(_Bucket(second))
        bucket = self._buckets[-1]
        bucket.received += received
        bucket.lost += lost
        self.received += received
        self.lost += lost
        self._prune(now)

    def _prune(self, now: float) -> None:
        oldest = int(now // 1.0) - int(self.window_s) + 1
        while self._buckets and self._buckets[0].second < oldest:
            self._buckets.popleft()

    def percent(self, now: float) -> float | None:
        """Share of frames lost over the last ``window_s`` (None: nothing heard in it)."""
        self._prune(now)
        received = sum(b.received for b in self._buckets)
        lost = max(0, sum(b.lost for b in self._buckets))
        if received == 0:
            return None
        return 100.0 * lost / (received + lost)


class ByteRate:
    """Bytes per second received over the last ``window_s`` (one-second buckets): what the link carries."""

    def __init__(self, window_s: float = 10.0) -> None:
        self.window_s = window_s
        self._buckets: deque[list[int]] = deque()  # [second, bytes]
        self._first: float | None = None

    def feed(self, size: int, now: float) -> None:
        second = int(now // 1.0)
        if self._first is None:
            self._first = now
        if not self._buckets or self._buckets[-1][0] != second:
            self._buckets.append([second, 0])
        self._buckets[-1][1] += size
        self._prune(now)

    def _prune(self, now: float) -> None:
        oldest = int(now // 1.0) - int(self.window_s) + 1
        while self._buckets and self._buckets[0][0] < oldest:
            self._buckets.popleft()

    def per_s(self, now: float) -> float | None:
        """Mean over the window (or over the time since the first byte, if shorter); None before any."""
        self._prune(now)
        if self._first is None:
            return None
        span = min(self.window_s, max(1.0, now - self._first))
        return sum(b for _s, b in self._buckets) / span

    def per_s_since(self, start: float, now: float) -> float | None:
        """Mean over the whole seconds from ``start`` (rounded up) to ``now``, within the window: what arrived
        since a change, not mixed with what came before it; None before a full second of it."""
        self._prune(now)
        first = max(math.ceil(start), int(now // 1.0) - int(self.window_s) + 1)
        span = now - first
        if span < 1.0:
            return None
        return sum(b for second, b in self._buckets if second >= first) / span


class RoundTrip:
    """TIMESYNC round trips: ``sent(ts1, now)`` for each request, ``answered(ts1, now)`` for each answer."""

    def __init__(self, window_s: float = 10.0, give_up_s: float = 10.0, max_pending: int = 32) -> None:
        self.window_s, self.give_up_s, self.max_pending = window_s, give_up_s, max_pending
        self._pending: dict[int, float] = {}
        self._samples: deque[tuple[float, float]] = deque()  # (answered at, round trip s)
        self.answered_count = 0

    def sent(self, ts1: int, now: float) -> None:
        self._pending = {k: at for k, at in self._pending.items() if now - at <= self.give_up_s}
        while len(self._pending) >= self.max_pending:
            del self._pending[next(iter(self._pending))]  # the oldest
        self._pending[ts1] = now

    def answered(self, ts1: int, now: float) -> float | None:
        """The round trip (s) of the request this answer echoes; None for one we did not send (or gave up on)."""
        at = self._pending.pop(ts1, None)
        if at is None:
            return None
        rtt = now - at
        self._samples.append((now, rtt))
        self.answered_count += 1
        self._prune(now)
        return rtt

    def _prune(self, now: float) -> None:
        while self._samples and now - self._samples[0][0] > self.window_s:
            self._samples.popleft()

    def latency_ms(self, now: float) -> float | None:
        """Median round trip over the window, ms (None: no answer in it)."""
        self._prune(now)
        if not self._samples:
            return None
        return 1000.0 * statistics.median(rtt for _at, rtt in self._samples)


@dataclass(frozen=True)
class RadioReading:
    """One RADIO_STATUS as received."""

    rssi: int
    remrssi: int
    txbuf: int
    noise: int
    remnoise: int
    rxerrors: int
    at: float


@dataclass(frozen=True)
class LinkQuality:
    """The figures the crew sees for one boat's link; None where unknown (or, for the radio, stale)."""

    loss_percent: float | None
    latency_ms: float | None
    rssi: int | None = None
    remrssi: int | None = None
    noise: int | None = None
    remnoise: int | None = None
    txbuf: int | None = None
    rxerrors: int | None = None
    radio_age_s: float | None = None  # of the last RADIO_STATUS, even when stale
    frames_received: int = 0
    frames_lost: int = 0
    rx_bytes_s: float | None = None  # what the link carried from this system over the window

    def fade_margin_db(self) -> tuple[float | None, float | None]:
        """Signal over noise at the local and the remote radio, dB."""
        local = None if self.rssi is None or self.noise is None else (self.rssi - self.noise) / SIK_RAW_PER_DB
        remote = None if self.remrssi is None or self.remnoise is None else (
            (self.remrssi - self.remnoise) / SIK_RAW_PER_DB)  # fmt: skip
        return local, remote

    def warnings(self) -> list[str]:
        out = []
        if self.loss_percent is not None and self.loss_percent >= LOSS_WARN_PERCENT:
            out.append(f"LINK POOR: {self.loss_percent:.0f} % of frames lost")
        local, remote = self.fade_margin_db()
        for where, margin in (("shore", local), ("boat", remote)):
            if margin is not None and margin < FADE_MARGIN_WARN_DB:
                out.append(f"RADIO SIGNAL LOW at the {where}: {margin:.0f} dB over noise")
        if self.txbuf is not None and self.txbuf < TXBUF_WARN_PERCENT:
            out.append(f"RADIO BUFFER FILLING: {self.txbuf} % free")
        if self.latency_ms is not None and self.latency_ms >= LATENCY_WARN_MS:
            out.append(f"LINK SLOW: round trip {self.latency_ms:.0f} ms")
        return out

    def to_dict(self) -> dict[str, object]:
        out = asdict(self)
        local, remote = self.fade_margin_db()
        out["fade_margin_db"], out["remote_fade_margin_db"] = local, remote
        if out["loss_percent"] is not None:
            out["loss_percent"] = round(float(self.loss_percent or 0.0), 1)
        if out["rx_bytes_s"] is not None:
            out["rx_bytes_s"] = round(float(self.rx_bytes_s or 0.0))
        if out["latency_ms"] is not None:
            out["latency_ms"] = round(float(self.latency_ms or 0.0), 1)
        return out


def quality(loss: SequenceLoss, rtt: RoundTrip, radio: RadioReading | None, now: float,
            radio_stale_s: float = 5.0, rx: ByteRate | None = None) -> LinkQuality:  # fmt: skip
    """The figures at ``now``; the radio's are None once its last RADIO_STATUS is older than ``radio_stale_s``."""
    age = None if radio is None else now - radio.at
    fresh = radio if radio is not None and age is not None and age <= radio_stale_s else None
    return LinkQuality(
        loss_percent=loss.percent(now), latency_ms=rtt.latency_ms(now),
        rssi=None if fresh is None else fresh.rssi, remrssi=None if fresh is None else fresh.remrssi,
        noise=None if fresh is None else fresh.noise, remnoise=None if fresh is None else fresh.remnoise,
        txbuf=None if fresh is None else fresh.txbuf, rxerrors=None if fresh is None else fresh.rxerrors,
        radio_age_s=age, frames_received=loss.received, frames_lost=max(0, loss.lost),
        rx_bytes_s=None if rx is None else rx.per_s(now),
    )  # fmt: skip


__all__ = ["FADE_MARGIN_WARN_DB", "LATENCY_WARN_MS", "LOSS_WARN_PERCENT", "TXBUF_WARN_PERCENT", "ByteRate",
           "LinkQuality", "RadioReading", "RoundTrip", "SequenceLoss", "quality", "sik_dbm"]  # fmt: skip
