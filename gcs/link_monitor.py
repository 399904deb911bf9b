"""Link quality of one connection, measured: feeds ``gcs.link_quality`` from what the connection receives.

::

    monitor = LinkMonitor(conn)            # subscribes; pings with TIMESYNC once a second
    q = monitor.quality(1)                 # LinkQuality of system 1: loss_percent, latency_ms, rssi, txbuf...
    monitor.close()

Threads: the connection's receive thread calls ``_on_message`` for every frame (a few dictionary updates under a
lock, nothing that waits); the monitor's own thread sends a TIMESYNC request every ``ping_s`` (a broadcast: every
flight controller on the link answers, each answer timed against the request it echoes) and calls ``on_tick``
listeners (the stream-rate governor) after it. ``quality`` may be called from any thread.
"""

from __future__ import annotations

import contextlib
import logging
import threading
import time
from collections.abc import Callable

from gcs.connection import Connection, Message
from gcs.errors import LinkError
from gcs.link_quality import ByteRate, LinkQuality, RadioReading, RoundTrip, SequenceLoss, quality

_log = logging.getLogger(__name__)
PING_S = 1.0
#: frames that never cross the air (the local radio injects its RADIO_STATUS) are not counted for loss
_LOCAL_TYPES = frozenset({"RADIO_STATUS", "RADIO"})


class LinkMonitor:
    """Loss, round trip and radio status per system id heard on ``conn`` (see the module doc)."""

    def __init__(self, conn: Connection, *, ping_s: float = PING_S, window_s: float = 10.0,
                 clock: Callable[[], float] = time.monotonic, ping: bool = True) -> None:  # fmt: skip
        if ping_s <= 0 or window_s < 1.0:
            raise ValueError(f"need ping_s > 0 and window_s >= 1, got {ping_s}, {window_s}")
        self.conn = conn
        self.ping_s = ping_s
        self.window_s = window_s
        self._clock = clock
        self._lock = threading.Lock()
        self._loss: dict[int, SequenceLoss] = {}
        self._rtt: dict[int, RoundTrip] = {}
        self._rx: dict[int, ByteRate] = {}
        self._radio: RadioReading | None = None
        self._radio_listeners: list[Callable[[RadioReading], object]] = []
        self._tick_listeners: list[Callable[[], None]] = []
        self._closing = threading.Event()
        self._unsubscribe = conn.subscribe(self._on_message)
        self._thread: threading.Thread | None = None
        if ping:
            self._thread = threading.Thread(target=self._run, name=f"link-monitor {conn.url}", daemon=True)
            self._thread.start()

    # --- public -------------------------------------------------------------------------------------------
    def quality(self, system_id: int) -> LinkQuality:
        now = self._clock()
        with self._lock:
            loss = self._loss.get(system_id) or SequenceLoss(self.window_s)
            rtt = self._rtt.get(system_id) or RoundTrip(self.window_s)
            return quality(loss, rtt, self._radio, now, rx=self._rx.get(system_id))

    def round_trip_s(self, system_id: int) -> float | None:
        """The TIMESYNC round trip to ``system_id`` (median over the window, s; None: no answer in it), for the
        transfers to fit their timeouts to (``gcs.vehicle.Vehicle(link_rtt_s=...)``)."""
        now = self._clock()
        with self._lock:
            rtt = self._rtt.get(system_id)
            ms = rtt.latency_ms(now) if rtt is not None else None
        return None if ms is None else ms / 1000.0

    def rx_bytes_s(self, since: float | None = None) -> float:
        """Bytes per second the link carried from every system on it (the radio's own status apart), over the
        window or, with ``since`` (this monitor's clock), over the whole seconds after it (0.0 before one)."""
        now = self._clock()
        with self._lock:
            if since is None:
                return sum(rate.per_s(now) or 0.0 for rate in self._rx.values())
            return sum(rate.per_s_since(since, now) or 0.0 for rate in self._rx.values())

    @property
    def radio(self) -> RadioReading | None:
        """The last RADIO_STATUS heard on this connection (however old)."""
        return self._radio

    def on_radio_status(self, callback: Callable[[RadioReading], object]) -> None:
        """``callback(reading)`` for each RADIO_STATUS, from the receive thread (be quick)."""
        self._radio_listeners.append(callback)

    def on_tick(self, callback: Callable[[], None]) -> None:
        """``callback()`` once per ``ping_s`` from the monitor's thread (may block briefly: it only delays pings)."""
        self._tick_listeners.append(callback)

    def ping(self) -> None:
        """Send one TIMESYNC request now (what the thread does every ``ping_s``)."""
        ts1 = time.monotonic_ns()  # unique and increasing: the answer echoes it
        now = self._clock()
        with self._lock:
            for rtt in self._rtt.values():
                rtt.sent(ts1, now)
        self.conn.send(self.conn.mav.timesync_encode(0, ts1))

    def close(self) -> None:
        self._closing.set()
        self._unsubscribe()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(2.0)

    # --- internals ----------------------------------------------------------------------------------------
    def _on_message(self, msg: Message) -> None:  # receive thread: quick
        kind = msg.get_type()
        now = self._clock()
        if kind in _LOCAL_TYPES:
            if kind == "RADIO_STATUS":
                self._on_radio_status(msg, now)
            return
        system = msg.get_srcSystem()
        with self._lock:
            loss = self._loss.get(system)
            if loss is None:
                loss = self._loss[system] = SequenceLoss(self.window_s)
                self._rtt[system] = RoundTrip(self.window_s)
                self._rx[system] = ByteRate(self.window_s)
            loss.feed((system, msg.get_srcComponent()), msg.get_seq(), now)
            self._rx[system].feed(len(msg.get_msgbuf()), now)
            if kind == "TIMESYNC" and msg.tc1 != 0:
                self._rtt[system].answered(int(msg.ts1), now)

    def _on_radio_status(self, msg: Message, now: float) -> None:
        reading = RadioReading(int(msg.rssi), int(msg.remrssi), int(msg.txbuf), int(msg.noise), int(msg.remnoise),
                               int(msg.rxerrors), now)  # fmt: skip
        self._radio = reading
        for callback in self._radio_listeners:
            try:
                callback(reading)
            except Exception:
                _log.exception("radio status listener %r failed", callback)

    def _run(self) -> None:
        while not self._closing.wait(self.ping_s):
            with contextlib.suppress(LinkError, OSError, ValueError):  # closing, or the transport is down
                self.ping()
            for callback in self._tick_listeners:
                try:
                    callback()
                except Exception:
                    _log.exception("link tick listener %r failed", callback)


__all__ = ["PING_S", "LinkMonitor"]
