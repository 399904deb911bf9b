"""MAVLink links of the simulated flight controller: transports, per-link codec and signing.

Connection strings are the ones pymavlink and MAVProxy users know:

=========================  ===================================================================
``udpin:HOST:PORT``        bind and serve whoever sends to us (replies go to every peer seen)
``udpout:HOST:PORT``       send to HOST:PORT from an ephemeral port, receive the replies
``tcpin:HOST:PORT``        listen, accept any number of clients
``tcp:HOST:PORT``          connect to a TCP server (reconnects, bounded, if it goes away)
``/dev/ttyX[,BAUD]``       serial device (pyserial), default 57600 baud
``...,radio=sik[:OPTS]``   any of the above through a simulated SiK radio pair (``RadioTransport``)
=========================  ===================================================================

Each ``Link`` has its own MAVLink codec (its own sequence numbers and, with a key, its own signing state, as
ArduPilot keeps per channel), parses robustly (garbage, bad CRC, truncated frames and unknown ids are counted and
dropped, never raised) and never blocks: sockets are non-blocking and the caller ``select``s on ``filenos()``.
"""

from __future__ import annotations

import contextlib
import errno
import socket
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim.link_spec import LinkKind, LinkSpec
from sim.radio_model import DOWN, UP, RadioParams, RadioStatus, SikRadioPair
from usvcore.signing import UNSIGNED_ALLOWED, SigningCodec, signing_timestamp

_MAX_READ_BYTES = 65536
_MAX_UDP_PEERS = 8
RADIO_SYSTEM_ID = 51  # SiK's RADIO_STATUS comes from system 51 ('3'), component 68 ('D')
RADIO_COMPONENT_ID = 68


# --- transports --------------------------------------------------------------------------------------------
class Transport:
    """Non-blocking byte transport. ``datagram``: each read chunk holds whole frames (UDP), so a partial frame left
    at the end of one is dropped instead of swallowing the start of the next."""

    datagram = False

    def filenos(self) -> list[int]:
        raise NotImplementedError

    def read(self) -> list[bytes]:
        """Every chunk available now (possibly none)."""
        raise NotImplementedError

    def write(self, data: bytes) -> None:
        raise NotImplementedError

    def close(self) -> None:
        raise NotImplementedError

    def describe(self) -> str:
        raise NotImplementedError


class UdpServer(Transport):
    """``udpin``: bound socket; replies go to every peer that has sent us something (at most 8, newest kept)."""

    datagram = True

    def __init__(self, host: str, port: int) -> None:
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._sock.bind((host, port))
        self._sock.setblocking(False)
        self.peers: list[tuple[str, int]] = []

    def filenos(self) -> list[int]:
        return [self._sock.fileno()]

    def read(self) -> list[bytes]:
        chunks: list[bytes] = []
        while True:
            try:
                data, addr = self._sock.recvfrom(_MAX_READ_BYTES)
            except (BlockingIOError, InterruptedError):
                return chunks
            except ConnectionRefusedError:  # ICMP from a peer that went away; the read is still fine next time
                continue
            except OSError:  # any other socket error: nothing more to read this turn
                return chunks
            if addr not in self.peers:
                self.peers.append(addr)
                del self.peers[:-_MAX_UDP_PEERS]
            chunks.append(data)

    def write(self, data: bytes) -> None:
        for addr in list(self.peers):
            try:
                self._sock.sendto(data, addr)
            except ConnectionRefusedError:
                self.peers.remove(addr)
            except OSError:
                pass  # buffer full, network unreachable...: drop the frame, as a radio would

    def close(self) -> None:
        self._sock.close()

    def describe(self) -> str:
        host, port = self._sock.getsockname()
        return f"udpin:{host}:{port}"


class UdpClient(Transport):
    """``udpout``: send to a fixed address, receive the replies on our ephemeral port."""

    datagram = True

    def __init__(self, host: str, port: int) -> None:
        self._addr = (host, port)
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.bind(("127.0.0.1" if host in ("127.0.0.1", "localhost") else "0.0.0.0", 0))
        self._sock.setblocking(False)

    def filenos(self) -> list[int]:
        return [self._sock.fileno()]

    def read(self) -> list[bytes]:
        chunks = []
        while True:
            try:
                chunks.append(self._sock.recv(_MAX_READ_BYTES))
            except (BlockingIOError, InterruptedError):
                return chunks
            except ConnectionRefusedError:  # nobody listening at the far end yet
                continue
            except OSError:
                return chunks

    def write(self, data: bytes) -> None:
        with contextlib.suppress(OSError):  # nobody listening, buffer full, unreachable: drop, as a radio would
            self._sock.sendto(data, self._addr)

    def close(self) -> None:
        self._sock.close()

    def describe(self) -> str:
        return f"udpout:{self._addr[0]}:{self._addr[1]}"


def _stream_write(sock: socket.socket, data: bytes) -> bool:
    """Write to a non-blocking stream socket; False if the peer is gone. Drops what does not fit at once."""
    try:
        sock.send(data)
    except (BlockingIOError, InterruptedError):
        pass
    except OSError:
        return False
    return True


def _stream_read(sock: socket.socket) -> tuple[list[bytes], bool]:
    """(chunks, still_open)."""
    chunks: list[bytes] = []
    while True:
        try:
            data = sock.recv(_MAX_READ_BYTES)
        except (BlockingIOError, InterruptedError):
            return chunks, True
        except OSError:
            return chunks, False
        if not data:
            return chunks, False
        chunks.append(data)


class TcpServer(Transport):
    """``tcpin``: listening socket; every accepted client gets all output, and all input is merged."""

    def __init__(self, host: str, port: int) -> None:
        self._listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._listener.bind((host, port))
        self._listener.listen(4)
        self._listener.setblocking(False)
        self._clients: list[socket.socket] = []

    def filenos(self) -> list[int]:
        return [self._listener.fileno()] + [c.fileno() for c in self._clients]

    def read(self) -> list[bytes]:
        while True:
            try:
                client, _ = self._listener.accept()
            except (BlockingIOError, InterruptedError):
                break
            client.setblocking(False)
            client.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self._clients.append(client)
        chunks: list[bytes] = []
        for client in list(self._clients):
            got, still_open = _stream_read(client)
            chunks.extend(got)
            if not still_open:
                self._drop(client)
        return chunks

    def _drop(self, client: socket.socket) -> None:
        self._clients.remove(client)
        client.close()

    def write(self, data: bytes) -> None:
        for client in list(self._clients):
            if not _stream_write(client, data):
                self._drop(client)

    def close(self) -> None:
        for client in self._clients:
            client.close()
        self._listener.close()

    def describe(self) -> str:
        host, port = self._listener.getsockname()
        return f"tcpin:{host}:{port}"


class TcpClient(Transport):
    """``tcp``: connect to a server; if it is not there (yet) or goes away, retry at most once a second."""

    RETRY_S = 1.0

    def __init__(self, host: str, port: int, wall: Callable[[], float] = time.monotonic) -> None:
        self._addr = (host, port)
        self._wall = wall
        self._sock: socket.socket | None = None
        self._next_try = 0.0
        self._connect()

    def _connect(self) -> None:
        if self._sock is not None or self._wall() < self._next_try:
            return
        self._next_try = self._wall() + self.RETRY_S
        sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        sock.setblocking(False)
        err = sock.connect_ex(self._addr)
        if err not in (0, errno.EINPROGRESS, errno.EWOULDBLOCK):
            sock.close()
            return
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._sock = sock

    def filenos(self) -> list[int]:
        return [] if self._sock is None else [self._sock.fileno()]

    def read(self) -> list[bytes]:
        self._connect()
        if self._sock is None:
            return []
        chunks, still_open = _stream_read(self._sock)
        if not still_open:
            self._sock.close()
            self._sock = None
        return chunks

    def write(self, data: bytes) -> None:
        self._connect()
        if self._sock is not None and not _stream_write(self._sock, data):
            self._sock.close()
            self._sock = None

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()

    def describe(self) -> str:
        return f"tcp:{self._addr[0]}:{self._addr[1]}"


class SerialTransport(Transport):
    """A serial device through pyserial (installed with MAVProxy), non-blocking."""

    def __init__(self, device: str, baud: int) -> None:
        import serial  # imported here: only serial links need it

        self._port = serial.Serial(device, baud, timeout=0, write_timeout=0)

    def filenos(self) -> list[int]:
        return [self._port.fileno()]

    def read(self) -> list[bytes]:
        waiting = self._port.in_waiting
        return [self._port.read(waiting)] if waiting else []

    def write(self, data: bytes) -> None:
        # pyserial raises its own timeout types when the buffer is full: drop the frame, as a radio would
        with contextlib.suppress(Exception):
            self._port.write(data)

    def close(self) -> None:
        self._port.close()

    def describe(self) -> str:
        return f"{self._port.port},{self._port.baudrate}"


class RadioTransport(Transport):
    """A transport behind a simulated SiK radio pair (``sim.radio_model``), on the wall clock (the peers' clock):
    what the flight controller writes goes boat -> shore through the model, what the far side sends comes shore ->
    boat, and the shore radio's RADIO_STATUS (unsigned, as a radio sends it) joins the stream toward the shore.
    Frames come out when the loop next reads or writes (it turns at least every control period).
    ``distance_m``: the boat's distance from home, which the signal fades with (set once the boat exists)."""

    def __init__(self, inner: Transport, params: RadioParams, wall: Callable[[], float] = time.monotonic) -> None:
        self.inner = inner
        self.datagram = inner.datagram
        self._wall = wall
        self.distance_m: Callable[[], float] = lambda: 0.0
        self.model = SikRadioPair(params, wall(), distance_m=lambda: self.distance_m())
        self._status_codec = mavlink.MAVLink(None, srcSystem=RADIO_SYSTEM_ID, srcComponent=RADIO_COMPONENT_ID)
        self._to_boat: list[bytes] = []

    def filenos(self) -> list[int]:
        return self.inner.filenos()

    def read(self) -> list[bytes]:
        now = self._wall()
        for chunk in self.inner.read():
            self.model.submit(UP, chunk, now)
        self._deliver(now)
        chunks, self._to_boat = self._to_boat, []
        return chunks

    def write(self, data: bytes) -> None:
        now = self._wall()
        self.model.submit(DOWN, data, now)
        self._deliver(now)

    def _deliver(self, now: float) -> None:
        for delivery in self.model.poll(now):
            if delivery.direction == UP:
                self._to_boat.append(delivery.data)
            elif delivery.status is not None:
                self.inner.write(self._radio_status(delivery.status))
            else:
                self.inner.write(delivery.data)

    def _radio_status(self, status: RadioStatus) -> bytes:
        msg = mavlink.MAVLink_radio_status_message(status.rssi, status.remrssi, status.txbuf, status.noise,
                                                   status.remnoise, status.rxerrors, status.fixed)  # fmt: skip
        data = bytes(msg.pack(self._status_codec))
        self._status_codec.seq = (self._status_codec.seq + 1) % 256
        return data

    def close(self) -> None:
        self.inner.close()

    def describe(self) -> str:
        return f"{self.inner.describe()},radio=sik"


def open_transport(spec: LinkSpec) -> Transport:
    """Open the transport for ``spec`` (behind its radio, if it has one); OSError (e.g. port in use) is re-raised
    naming the link."""
    inner = _open_plain(spec)
    return inner if spec.radio is None else RadioTransport(inner, spec.radio)


def _open_plain(spec: LinkSpec) -> Transport:
    try:
        if spec.kind is LinkKind.UDP_IN:
            return UdpServer(spec.host, spec.port)
        if spec.kind is LinkKind.UDP_OUT:
            return UdpClient(spec.host, spec.port)
        if spec.kind is LinkKind.TCP_IN:
            return TcpServer(spec.host, spec.port)
        if spec.kind is LinkKind.TCP_OUT:
            return TcpClient(spec.host, spec.port)
        return SerialTransport(spec.device, spec.baud)
    except OSError as exc:
        raise OSError(exc.errno, f"link {spec.text!r}: {exc.strerror or exc}") from exc


# --- the link: transport + codec + signing ------------------------------------------------------------------
@dataclass
class LinkStats:
    received: int = 0
    sent: int = 0
    forwarded: int = 0
    bad_frames: int = 0
    rejected_unsigned: int = 0


@dataclass
class Link:
    """One MAVLink channel: its transport, its codec (sequence, signing) and its counters.

    ``receive()`` returns only good messages; frames that fail to parse (garbage, CRC, truncation, unknown id,
    unsigned while signing is on) are counted in ``stats`` and dropped.
    """

    index: int
    transport: Transport
    source_system: int = 1
    source_component: int = mavlink.MAV_COMP_ID_AUTOPILOT1
    stats: LinkStats = field(default_factory=LinkStats)

    def __post_init__(self) -> None:
        self.mav = SigningCodec(self, self.source_system, self.source_component)
        self.mav.robust_parsing = True
        self.name = self.transport.describe()

    # the codec writes through us
    def write(self, data: bytes) -> None:
        self.transport.write(data)

    def enable_signing(self, key: bytes, unix_time_s: float | None = None,
                       streams: dict[tuple[int, int, int], int] | None = None) -> None:  # fmt: skip
        """Sign everything we send; refuse unsigned input except radio status (as ArduPilot), and replays.

        ``streams``: the last timestamp accepted per (link id, system, component), one dict for all the flight
        controller's links (as ArduPilot keeps one table), so a frame recorded on one link is refused on another."""
        if len(key) != 32:
            raise ValueError(f"signing key must be 32 bytes, got {len(key)}")
        if streams is not None:
            self.mav.signing.stream_timestamps = streams
        self.mav.signing.secret_key = key
        self.mav.signing.sign_outgoing = True
        self.mav.signing.link_id = self.index & 0xFF
        self.mav.signing.timestamp = signing_timestamp(time.time() if unix_time_s is None else unix_time_s)
        self.mav.signing.allow_unsigned_callback = lambda _mav, msg_id: msg_id in UNSIGNED_ALLOWED

    def disable_signing(self) -> None:
        """Back to unsigned: send unsigned, accept anything."""
        self.mav.signing.secret_key = None
        self.mav.signing.sign_outgoing = False
        self.mav.signing.allow_unsigned_callback = None

    @property
    def signing(self) -> bool:
        return self.mav.signing.secret_key is not None

    def feed(self, data: bytes, datagram: bool = False) -> list[mavlink.MAVLink_message]:
        """Parse ``data``; return the good messages. ``datagram``: ``data`` is one UDP datagram (see Transport)."""
        good = []
        for msg in self.mav.parse_buffer(data) or ():
            if isinstance(msg, mavlink.MAVLink_bad_data | mavlink.MAVLink_unknown):
                if "signature" in getattr(msg, "reason", ""):
                    self.stats.rejected_unsigned += 1
                else:
                    self.stats.bad_frames += 1
                continue
            good.append(msg)
        if datagram and self.mav.buf_len() > 0:  # a truncated frame: forget it (pymavlink has no reset method)
            self.stats.bad_frames += 1
            self.mav.buf, self.mav.buf_index = bytearray(), 0
            self.mav.expected_length = mavlink.HEADER_LEN_V1 + 2
        self.stats.received += len(good)
        return good

    def receive(self) -> list[mavlink.MAVLink_message]:
        messages: list[mavlink.MAVLink_message] = []
        for chunk in self.transport.read():
            messages.extend(self.feed(chunk, self.transport.datagram))
        return messages

    def send(self, msg: mavlink.MAVLink_message) -> None:
        self.mav.send(msg)
        self.stats.sent += 1

    def forward(self, msg: mavlink.MAVLink_message) -> None:
        """Send another system's message on unchanged (its own sequence number and signature)."""
        self.transport.write(bytes(msg.get_msgbuf()))
        self.stats.forwarded += 1

    def filenos(self) -> list[int]:
        return self.transport.filenos()

    def close(self) -> None:
        self.transport.close()


def open_links(specs: Iterable[LinkSpec], system_id: int = 1) -> list[Link]:
    """Open every link; on failure close the ones already open and re-raise."""
    links: list[Link] = []
    try:
        for index, spec in enumerate(specs):
            links.append(Link(index, open_transport(spec), source_system=system_id))
    except Exception:
        for link in links:
            link.close()
        raise
    return links
