"""A UDP proxy between two loopback ports that loses, duplicates and reorders datagrams (seeded), for tests and
benchmarks of protocols that must survive a bad radio link.

::

    peer A ──► 127.0.0.1:listen_port ─┐            ┌─► 127.0.0.1:forward_port ──► peer B
                                      └─ LossyProxy ┘
    peer A ◄── (same socket) ◄────────────────────── (its own socket) ◄────────── peer B

Peer A is whoever sends to ``listen_port`` (its address is learnt from its datagrams, as a pymavlink ``udpin``
does); peer B listens on ``forward_port``. Each datagram, in either direction, is independently dropped with
probability ``drop``, else sent twice with probability ``duplicate``, and held back ``reorder_delay_s`` (so later
datagrams overtake it) with probability ``reorder``. ``drop=1.0`` is a dead link. ``set_drop`` changes the loss
while running. The proxy thread stops by itself after ``lifetime_s`` so a failed test cannot leave it behind.

Usage::

    with LossyProxy(listen_port, forward_port, LinkImpairment(drop=0.2, duplicate=0.05, reorder=0.05), seed=1):
        ...
"""

from __future__ import annotations

import collections
import contextlib
import heapq
import random
import selectors
import socket
import threading
import time
from dataclasses import dataclass, field

LOOPBACK = "127.0.0.1"


@dataclass(frozen=True)
class LinkImpairment:
    """Per-datagram probabilities (each in [0, 1]) and the hold-back time of a reordered datagram."""

    drop: float = 0.0
    duplicate: float = 0.0
    reorder: float = 0.0
    reorder_delay_s: float = 0.02

    def __post_init__(self) -> None:
        for name in ("drop", "duplicate", "reorder"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"LinkImpairment.{name} must be a probability in [0, 1], got {value!r}")
        if not 0.0 <= self.reorder_delay_s <= 1.0:
            raise ValueError(f"LinkImpairment.reorder_delay_s must be in [0, 1] s, got {self.reorder_delay_s!r}")


@dataclass
class DirectionStats:
    received: int = 0
    #: MAVLink message ids of the datagrams received (the first frame of each), e.g. to wait for a transfer's items
    message_ids: collections.Counter[int] = field(default_factory=collections.Counter)
    forwarded: int = 0
    dropped: int = 0
    duplicated: int = 0
    reordered: int = 0


@dataclass
class ProxyStats:
    to_forward: DirectionStats = field(default_factory=DirectionStats)  # A -> B
    to_listen: DirectionStats = field(default_factory=DirectionStats)  # B -> A


class LossyProxy:
    """Start with ``start()`` or a ``with`` block; ``stop()`` joins the thread (bounded)."""

    def __init__(
        self,
        listen_port: int,
        forward_port: int,
        impairment: LinkImpairment = LinkImpairment(),
        *,
        seed: int = 0,
        lifetime_s: float = 120.0,
    ) -> None:
        if not lifetime_s > 0:
            raise ValueError(f"lifetime_s must be > 0, got {lifetime_s!r}")
        self.listen_port = listen_port
        self.forward_port = forward_port
        self.impairment = impairment
        self.lifetime_s = lifetime_s
        self.stats = ProxyStats()
        self._random = random.Random(seed)
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._listen = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._listen.bind((LOOPBACK, listen_port))
        self._forward = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._forward.bind((LOOPBACK, 0))
        self._peer_a: tuple[str, int] | None = None
        self._held: list[tuple[float, int, socket.socket, tuple[str, int], bytes]] = []
        self._held_counter = 0
        self._thread = threading.Thread(target=self._run, name=f"lossy-proxy-{listen_port}", daemon=True)

    def set_drop(self, drop: float) -> None:
        """Change the drop probability while running (e.g. a link outage mid-transfer)."""
        with self._lock:
            imp = self.impairment
        self.set_impairment(LinkImpairment(drop, imp.duplicate, imp.reorder, imp.reorder_delay_s))

    def set_impairment(self, impairment: LinkImpairment) -> None:
        """Change the whole impairment while running (``reorder=1.0`` holds every datagram back: a latency)."""
        with self._lock:
            self.impairment = impairment

    def start(self) -> LossyProxy:
        self._thread.start()
        return self

    def stop(self, timeout_s: float = 2.0) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout_s)
        self._listen.close()
        self._forward.close()

    def __enter__(self) -> LossyProxy:
        return self.start()

    def __exit__(self, *exc_info) -> None:
        self.stop()

    # --- the loop -----------------------------------------------------------------------------------------------
    def _run(self) -> None:
        end = time.monotonic() + self.lifetime_s
        with selectors.DefaultSelector() as selector:
            selector.register(self._listen, selectors.EVENT_READ)
            selector.register(self._forward, selectors.EVENT_READ)
            while not self._stop.is_set() and time.monotonic() < end:
                wait = 0.05
                if self._held:
                    wait = min(wait, max(0.0, self._held[0][0] - time.monotonic()))
                for key, _ in selector.select(wait):
                    assert isinstance(key.fileobj, socket.socket)  # only sockets are registered
                    self._receive(key.fileobj)
                self._release_due()

    def _receive(self, sock: socket.socket) -> None:
        try:
            data, address = sock.recvfrom(65535)
        except OSError:
            return  # e.g. ICMP port unreachable from a peer that is not up yet
        if sock is self._listen:
            self._peer_a = address
            self._pass(data, self._forward, (LOOPBACK, self.forward_port), self.stats.to_forward)
        elif self._peer_a is not None:
            self._pass(data, self._listen, self._peer_a, self.stats.to_listen)

    def _pass(self, data: bytes, out: socket.socket, to: tuple[str, int], stats: DirectionStats) -> None:
        with self._lock:
            imp = self.impairment
        stats.received += 1
        if len(data) >= 10 and data[0] == 0xFD:  # MAVLink 2: msgid in bytes 7-9, little-endian
            stats.message_ids[data[7] | data[8] << 8 | data[9] << 16] += 1
        elif len(data) >= 6 and data[0] == 0xFE:  # MAVLink 1: msgid in byte 5
            stats.message_ids[data[5]] += 1
        roll = self._random.random
        if roll() < imp.drop:
            stats.dropped += 1
            return
        copies = 2 if roll() < imp.duplicate else 1
        stats.duplicated += copies - 1
        if roll() < imp.reorder:
            stats.reordered += 1
            self._held_counter += 1
            heapq.heappush(self._held, (time.monotonic() + imp.reorder_delay_s, self._held_counter, out, to, data))
            copies -= 1
        for _ in range(copies):
            self._sendto(out, to, data)
        stats.forwarded += 1

    def _release_due(self) -> None:
        now = time.monotonic()
        while self._held and self._held[0][0] <= now:
            _, _, out, to, data = heapq.heappop(self._held)
            self._sendto(out, to, data)

    @staticmethod
    def _sendto(sock: socket.socket, to: tuple[str, int], data: bytes) -> None:
        with contextlib.suppress(OSError):  # the far end is not listening (yet): a lost datagram, as on a radio
            sock.sendto(data, to)
