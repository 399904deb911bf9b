"""Routing MAVLink between one vehicle link and the shore app, as mavlink-router or MAVProxy do for ground stations.

The stop process (``web.stop_process``) owns each vehicle link (a radio on a serial port has one owner) through a
``gcs.Connection`` of its own; an ``AppEndpoint`` is a UDP socket on 127.0.0.1 that the app's own ``Connection``
reaches with ``udpout:127.0.0.1:PORT``. Every chunk of bytes read off the vehicle link goes to the app as it came,
and every datagram from the app goes onto the vehicle link as it came: frames are never decoded or re-encoded, so
the app's MAVLink 2 signatures reach the flight controller, and the flight controller's reach the app, unchanged.

The app's address is learned from its datagrams (its 1 Hz HEARTBEAT), as pymavlink's ``udpin`` does; a datagram
from any other port on this machine becomes the new peer, which is harmless: signed frames are checked end to end.
"""

from __future__ import annotations

import contextlib
import socket
import threading
from collections.abc import Callable

#: the largest datagram read at once (a MAVLink 2 frame is at most 280 bytes; a serial read may hold several)
_DATAGRAM_BYTES = 65536


class AppEndpoint:
    """A UDP socket on ``127.0.0.1:port`` (0: any free port, read back as ``port``) routing to ``write``, the
    vehicle link's raw writer; ``forward(data)`` sends vehicle bytes to the app. ``datagrams_in`` / ``datagrams_out``
    count what passed each way."""

    def __init__(self, port: int, write: Callable[[bytes], None] | None = None) -> None:
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.bind(("127.0.0.1", port))
        except OSError:
            self._sock.close()
            raise
        self._sock.settimeout(0.2)
        self.port: int = self._sock.getsockname()[1]
        self.write = write
        self._peer: tuple[str, int] | None = None
        self._closing = threading.Event()
        self.datagrams_in = 0
        self.datagrams_out = 0
        self._thread = threading.Thread(target=self._loop, name=f"mavlink-router app {self.port}", daemon=True)

    @property
    def url(self) -> str:
        """What the app opens to reach the vehicle through this endpoint."""
        return f"udpout:127.0.0.1:{self.port}"

    def start(self) -> None:
        self._thread.start()

    def forward(self, data: bytes) -> None:
        """Vehicle -> app (called from the vehicle link's receive thread): dropped until the app has spoken."""
        peer = self._peer
        if peer is None or self._closing.is_set():
            return
        with contextlib.suppress(OSError):  # the app is gone for now: its next datagram brings it back
            self._sock.sendto(data, peer)
            self.datagrams_out += 1

    def _loop(self) -> None:
        while not self._closing.is_set():
            try:
                data, peer = self._sock.recvfrom(_DATAGRAM_BYTES)
            except TimeoutError:
                continue
            except OSError:
                if self._closing.is_set():
                    return
                continue  # an ICMP "port unreachable" from a peer that went away, reported on the next read
            self._peer = peer
            self.datagrams_in += 1
            write = self.write
            if write is not None:
                with contextlib.suppress(Exception):  # a closed or reconnecting link: the app's next frame retries
                    write(data)

    def close(self) -> None:
        self._closing.set()
        if self._thread.is_alive():  # closed before start when the vehicle link could not open
            self._thread.join(2.0)
        self._sock.close()


__all__ = ["AppEndpoint"]
