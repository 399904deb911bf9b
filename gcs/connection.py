"""One MAVLink link from the shore: transport, receive thread, 1 Hz heartbeat, per-vehicle link state.

pymavlink's ``mavutil`` is used only as the byte transport (UDP in/out, TCP client/server, serial). The codec is
our own MAVLink 2 ``ardupilotmega`` instance, so no module global or environment variable picks the protocol, and
signing is set on exactly this link.

Threads: the receive thread waits on the transport (``select``, no busy loop), decodes, writes the tlog, and
dispatches every message to the subscribers; it must therefore never be blocked by them (subscribers do little:
append to a list, set an event). The heartbeat thread sends HEARTBEAT (MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID) at
1 Hz and checks each vehicle's link. ``send`` is thread-safe and direct (no queue), so an emergency stop is never
behind a mission transfer's messages.

Link state follows the MAVLink heartbeat protocol: "On RF telemetry links, components typically publish their
heartbeat at 1 Hz and consider another system to have disconnected if four or five messages are not received"
(mavlink.io, services/heartbeat). A vehicle is LOST after ``lost_after_s`` = 5 s without a flight-controller
HEARTBEAT (five missed at 1 Hz), and REGAINED when one arrives again.
"""

from __future__ import annotations

import contextlib
import enum
import logging
import os
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any, TypeAlias

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.errors import LinkError, LinkTimeout
from usvcore.signing import UNSIGNED_ALLOWED, SigningCodec, signing_timestamp

HEARTBEAT_PERIOD_S = 1.0
#: The heartbeat protocol's disconnection time on RF links: five missed 1 Hz heartbeats.
LINK_LOST_AFTER_S = 5.0
_log = logging.getLogger(__name__)
_READ_BYTES = 65536
_RECONNECT_S = 0.5  # between attempts to reach a TCP server that went away


#: live transports pymavlink opens for us; anything else is a serial device
_NETWORK_PREFIXES = ("udpin:", "udpout:", "udp:", "udpbcast:", "tcp:", "tcpin:")
#: SiK telemetry radios and ArduPilot's telemetry ports default to 57600 baud
DEFAULT_BAUD = 57600


def _open_transport(url: str, source_system: int, source_component: int) -> Any:
    """A pymavlink transport for a live link (never a log file, which mavutil would replay); LinkError if not."""
    device, baud = url.strip(), DEFAULT_BAUD
    if not device:
        raise LinkError("empty connection string: expected udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT, "
                        "tcpin:HOST:PORT or a serial device such as /dev/ttyUSB0,57600")  # fmt: skip
    network = device.startswith(_NETWORK_PREFIXES)
    if network:
        _check_address(url, device)
    else:
        name, _, baud_text = device.partition(",")
        if baud_text:
            try:
                baud = int(baud_text)
            except ValueError:
                raise LinkError(f"connection {url!r}: baud rate {baud_text!r} is not an integer") from None
        device = name
        if os.path.isfile(device) or not device.startswith(("/dev/", "COM")):
            raise LinkError(
                f"connection {url!r} is not a link: expected udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT, "
                "tcpin:HOST:PORT or a serial device such as /dev/ttyUSB0,57600"
            )
    try:
        transport = mavutil.mavlink_connection(
            device, baud=baud, source_system=source_system, source_component=source_component, autoreconnect=True,
            retries=0,  # TCP: one attempt, a clear error at once (pymavlink would print and sleep between tries)
        )  # fmt: skip
    except Exception as exc:  # pymavlink raises OSError, ValueError, serial errors...
        raise LinkError(f"cannot open MAVLink connection {url!r}: {exc}") from exc
    if isinstance(transport, mavutil.mavtcp):
        _quiet_tcp_reconnect(transport)
    return transport


def _check_address(url: str, device: str) -> None:
    """``KIND:HOST:PORT`` with a port of 1..65535; LinkError naming what is wrong (pymavlink would fail later, in a
    thread, with a traceback)."""
    _kind, _, address = device.partition(":")
    host, sep, port_text = address.rpartition(":")
    if not sep or not host:
        raise LinkError(f"connection {url!r}: expected {_kind}:HOST:PORT, e.g. {_kind}:127.0.0.1:14550")
    try:
        port = int(port_text)
    except ValueError:
        raise LinkError(f"connection {url!r}: port {port_text!r} is not a number") from None
    if not 1 <= port <= 65535:
        raise LinkError(f"connection {url!r}: port {port} is outside 1..65535")


def _quiet_tcp_reconnect(transport: Any) -> None:
    """Make a pymavlink TCP client reconnect without printing to stdout and keep ``fd`` on the new socket.

    pymavlink prints "EOF on TCP socket" / "Attempting reconnect" (which would corrupt ``watch --json`` output)
    and leaves ``fd`` on the closed socket, so ``select`` never wakes again. Here a lost server is retried once per
    call (the heartbeat's write and the receive loop call it about once a second) until it is back.
    """

    lock = threading.Lock()  # the heartbeat's write and the receive loop may both try

    def reconnect() -> None:
        with lock:
            if transport.port is not None:
                transport.port.close()
                transport.port = None
            transport.do_connect()  # one attempt (retries 0): OSError while the vehicle is away
            port: Any = transport.port  # do_connect set it (or raised)
            transport.fd = port.fileno()

    transport.retries = 0
    transport.reconnect = reconnect
    transport.handle_eof = reconnect
    transport.handle_disconnect = reconnect


class LinkState(enum.Enum):
    """A vehicle's link as the heartbeat protocol sees it."""

    CONNECTED = "connected"
    LOST = "lost"
    REGAINED = "regained"


@dataclass(frozen=True)
class VehicleLink:
    """What the connection knows about one vehicle (one system id) heard on the link."""

    system_id: int
    state: LinkState
    last_heartbeat_s: float  # time.monotonic() of the last flight-controller HEARTBEAT
    autopilot: int
    vehicle_type: int
    times_lost: int


Message: TypeAlias = mavlink.MAVLink_message  # Any to mypy: pymavlink ships no types
Callback = Callable[[Message], None]
LinkCallback = Callable[[VehicleLink], None]


def text_field(value: str | bytes) -> str:
    """A MAVLink char[N] field (STATUSTEXT.text, PARAM_VALUE.param_id, NAMED_VALUE_FLOAT.name) as a string: bytes
    decoded, cut at the first NUL (a full-length field has none)."""
    if isinstance(value, bytes):
        value = value.decode("utf-8", errors="replace")
    return value.split("\x00", 1)[0]


@dataclass
class _Subscription:
    callback: Callback
    types: frozenset[str] | None


class Connection:
    """One MAVLink link.

    Parameters
    ----------
    url:
        pymavlink connection string: ``udpin:127.0.0.1:14550``, ``udpout:HOST:PORT``, ``tcp:HOST:PORT``,
        ``tcpin:127.0.0.1:PORT``, or a serial device (``/dev/ttyUSB0`` at 57600 baud, or ``/dev/ttyUSB0,115200``).
    source_system, source_component:
        Our ids (255 / MAV_COMP_ID_MISSIONPLANNER by convention for a ground station).
    signing_key:
        32-byte MAVLink 2 signing key (``gcs.signing.load_signing_key``). Outgoing messages are signed; incoming
        unsigned messages (but a radio's RADIO_STATUS), replays and other keys' are dropped unless
        ``accept_unsigned``.
    tlog_path:
        Record every received message as a .tlog (``gcs.tlog.TlogWriter``).
    heartbeat:
        Send our own 1 Hz HEARTBEAT.
    lost_after_s:
        Seconds without a vehicle HEARTBEAT before its link is LOST (the heartbeat protocol's 5 s by default).
    heartbeat_type:
        MAV_TYPE of our HEARTBEAT: MAV_TYPE_GCS for a ground station, MAV_TYPE_ONBOARD_CONTROLLER for a companion.
    signing_link_id:
        The link id our signed frames carry (0..255). Two senders signing with one key under the same system and
        component ids need different link ids: each (link id, system, component) is a stream whose timestamps
        must rise, so one sender's frames would look replayed behind the other's.
    on_raw:
        Called from the receive thread with every chunk of bytes as it came off the link, before it is parsed
        (a router forwards them unchanged, signatures included: ``web.mavlink_router``); it must be quick.
    heartbeat_status:
        Called before each HEARTBEAT for its ``(system_status, custom_mode)`` (MAV_STATE, and a mode number of the
        component's own); None sends (MAV_STATE_ACTIVE, 0). A component whose state changes (a companion engaged or
        not) says so in every beat.
    """

    def __init__(
        self,
        url: str,
        *,
        source_system: int = 255,
        source_component: int = mavlink.MAV_COMP_ID_MISSIONPLANNER,
        signing_key: bytes | None = None,
        tlog_path: str | None = None,
        heartbeat: bool = True,
        lost_after_s: float = LINK_LOST_AFTER_S,
        accept_unsigned: bool = False,
        clock: Callable[[], float] = time.monotonic,
        heartbeat_type: int = mavlink.MAV_TYPE_GCS,
        heartbeat_status: Callable[[], tuple[int, int]] | None = None,
        signing_link_id: int = 0,
        on_raw: Callable[[bytes], None] | None = None,
    ) -> None:
        if not 1 <= source_system <= 255:
            raise ValueError(f"source_system must be 1..255, got {source_system}")
        if not 0 <= source_component <= 255:
            raise ValueError(f"source_component must be 0..255, got {source_component}")
        if not 0 <= signing_link_id <= 255:
            raise ValueError(f"signing_link_id must be 0..255, got {signing_link_id}")
        if lost_after_s <= 0:
            raise ValueError(f"lost_after_s must be > 0, got {lost_after_s}")
        if signing_key is not None and len(signing_key) != 32:
            raise ValueError(f"signing_key must be 32 bytes, got {len(signing_key)}")
        self.url = url
        self.source_system = source_system
        self.source_component = source_component
        self.lost_after_s = lost_after_s
        self.heartbeat_type = heartbeat_type
        self._heartbeat_status = heartbeat_status
        self._clock = clock
        self._signing_link_id = signing_link_id
        self._on_raw = on_raw
        self._transport = _open_transport(url, source_system, source_component)
        self._mav = SigningCodec(self._transport, srcSystem=source_system, srcComponent=source_component)
        self._mav.robust_parsing = True
        if signing_key is not None:
            self._setup_signing(signing_key, accept_unsigned)
        self._tlog = None
        if tlog_path is not None:
            from gcs.tlog import TlogWriter  # C1's module; imported only when asked for

            self._tlog = TlogWriter(tlog_path)
        self._send_lock = threading.Lock()
        self._subs_lock = threading.Lock()
        self._subs: list[_Subscription] = []
        self._link_subs: list[LinkCallback] = []
        self._links: dict[int, VehicleLink] = {}
        self._last_heartbeat: dict[int, Message] = {}
        self._links_changed = threading.Condition()
        self._closing = threading.Event()
        self.messages_received = 0
        self._rx = threading.Thread(target=self._receive_loop, name=f"mavlink-rx {url}", daemon=True)
        self._rx.start()
        self._hb = threading.Thread(
            target=self._heartbeat_loop, args=(heartbeat,), name=f"mavlink-hb {url}", daemon=True
        )
        self._hb.start()

    # --- public API -----------------------------------------------------------------------------------------
    @property
    def mav(self) -> mavlink.MAVLink:
        """The codec, to build messages: ``conn.mav.command_long_encode(...)`` (send them with ``send``)."""
        return self._mav

    def send(self, msg: Message, *, source_system: int | None = None) -> None:
        """Encode (sign when a key is set) and send one message. Thread-safe; never waits for other traffic.

        ``source_system`` sends this one message under another system id (a companion's RC override must come
        from the flight controller's GCS id, SYSID_MYGCS); the link's own id is kept for everything else.
        """
        if self._closing.is_set():
            raise LinkError(f"connection {self.url} is closed")
        if source_system is not None and not 1 <= source_system <= 255:
            raise ValueError(f"source_system must be 1..255, got {source_system}")
        with self._send_lock:  # held only for one encode + one socket write
            if source_system is None:
                self._mav.send(msg)
                return
            own = self._mav.srcSystem
            self._mav.srcSystem = source_system
            try:
                self._mav.send(msg)
            finally:
                self._mav.srcSystem = own

    def write_raw(self, data: bytes) -> None:
        """Write bytes as they are (frames another program encoded and signed) onto the link. Thread-safe."""
        if self._closing.is_set():
            raise LinkError(f"connection {self.url} is closed")
        with self._send_lock:
            self._transport.write(data)

    def subscribe(self, callback: Callback, types: Iterable[str] | None = None) -> Callable[[], None]:
        """Call ``callback(msg)`` from the receive thread for every message (of ``types``, if given).

        Returns a function that unsubscribes. Callbacks must be quick and must not call ``wait_for``.
        """
        sub = _Subscription(callback, frozenset(types) if types is not None else None)
        with self._subs_lock:
            self._subs = [*self._subs, sub]  # copy-on-write: dispatch iterates without the lock

        def unsubscribe() -> None:
            with self._subs_lock:
                self._subs = [s for s in self._subs if s is not sub]

        return unsubscribe

    def subscribe_link(self, callback: LinkCallback) -> Callable[[], None]:
        """Call ``callback(VehicleLink)`` whenever a vehicle appears, is LOST or is REGAINED."""
        with self._subs_lock:
            self._link_subs = [*self._link_subs, callback]

        def unsubscribe() -> None:
            with self._subs_lock:
                self._link_subs = [c for c in self._link_subs if c is not callback]

        return unsubscribe

    def wait_for(
        self,
        predicate: Callable[[Message], bool] | None = None,
        timeout_s: float = 1.0,
        types: Iterable[str] | None = None,
    ) -> Message | None:
        """Block until a message (of ``types``) satisfies ``predicate``; None after ``timeout_s``."""
        found: list[Message] = []
        event = threading.Event()

        def on_message(msg: Message) -> None:
            if not event.is_set() and (predicate is None or predicate(msg)):
                found.append(msg)
                event.set()

        unsubscribe = self.subscribe(on_message, types)
        try:
            event.wait(timeout_s)
        finally:
            unsubscribe()
        return found[0] if found else None

    def vehicles(self) -> dict[int, VehicleLink]:
        """Every vehicle (flight controller) heard so far, by system id."""
        with self._links_changed:
            return dict(self._links)

    def link(self, system_id: int) -> VehicleLink | None:
        with self._links_changed:
            return self._links.get(system_id)

    def last_heartbeat(self, system_id: int) -> Message | None:
        """The flight controller's latest HEARTBEAT (so a state tracker made later starts with mode and armed)."""
        with self._links_changed:
            return self._last_heartbeat.get(system_id)

    def wait_vehicle(self, system_id: int | None = None, timeout_s: float = 5.0) -> VehicleLink:
        """Wait for a flight controller's HEARTBEAT (of ``system_id``, or any); raise LinkTimeout if none comes."""

        def heard() -> VehicleLink | None:
            for link in self._links.values():
                if (system_id is None or link.system_id == system_id) and link.state != LinkState.LOST:
                    return link
            return None

        with self._links_changed:
            link = self._links_changed.wait_for(heard, timeout_s)  # the predicate's last answer
            if link is not None:
                return link
        who = "any vehicle" if system_id is None else f"vehicle {system_id}"
        hint = self.signing_hint()
        raise LinkTimeout(f"no HEARTBEAT from {who} on {self.url} within {timeout_s:.1f} s"
                          + (f"; signing is the likely cause: {hint}" if hint else ""))  # fmt: skip

    @property
    def signing(self) -> bool:
        """This link signs what it sends (and, unless made with ``accept_unsigned``, drops unsigned input)."""
        return self._mav.signing.secret_key is not None

    def signing_hint(self) -> str | None:
        """Why a silent vehicle is likely silent because of MAVLink 2 signing, in words; None if signing looks fine.

        From the codec's counters: signed frames heard while this link has no key (the vehicle then ignores our
        unsigned messages), signatures that do not match our key (a wrong key), or unsigned frames dropped because
        this link signs and the vehicle does not."""
        sig = self._mav.signing
        if sig.secret_key is None:
            if sig.sig_count:
                return (f"the vehicle signs its messages ({sig.sig_count} signed frames heard) and this link has no "
                        "signing key, so the vehicle likely ignores ours: give the vehicle's key (--signing-key)")
            return None
        if sig.badsig_count and not sig.goodsig_count:
            return (f"{sig.badsig_count} frames from the vehicle carry a signature that does not match our signing "
                    "key: the key is likely wrong")
        if sig.reject_count and not sig.goodsig_count:
            return (f"{sig.reject_count} unsigned frames were dropped because this link signs: the vehicle likely "
                    "has no signing set up (or another key)")
        return None

    def close(self, timeout_s: float = 2.0) -> None:
        """Stop both threads (joined, bounded by ``timeout_s``), close the transport and the tlog."""
        if self._closing.is_set():
            return
        self._closing.set()
        for thread in (self._hb, self._rx):
            if thread is not threading.current_thread():
                thread.join(timeout_s)
        try:
            if getattr(self._transport, "port", None) is not None or not isinstance(self._transport, mavutil.mavtcp):
                self._transport.close()
        finally:
            if self._tlog is not None:
                self._tlog.close()

    def __enter__(self) -> Connection:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    # --- internals ------------------------------------------------------------------------------------------
    def _setup_signing(self, key: bytes, accept_unsigned: bool) -> None:
        signing = self._mav.signing
        signing.secret_key = key
        signing.sign_outgoing = True
        signing.link_id = self._signing_link_id
        signing.timestamp = signing_timestamp(time.time())
        if accept_unsigned:
            signing.allow_unsigned_callback = lambda _mav, _msg_id: True
        else:  # a telemetry radio's RADIO_STATUS is unsigned (it cannot sign); everything else must be
            signing.allow_unsigned_callback = lambda _mav, msg_id: msg_id in UNSIGNED_ALLOWED

    def _receive_loop(self) -> None:
        tcp = isinstance(self._transport, mavutil.mavtcp)
        while not self._closing.is_set():
            if tcp and self._transport.port is None:  # the server went away: its fd is closed, select cannot wait
                try:
                    self._transport.reconnect()
                except OSError:
                    self._closing.wait(_RECONNECT_S)
                    continue
            try:
                if not self._transport.select(0.1):
                    continue
                data = self._transport.recv(_READ_BYTES)  # all that is waiting (TCP would read ~8 bytes)
            except (OSError, ValueError):
                if self._closing.is_set():
                    return
                time.sleep(0.1)  # a serial/TCP transport reconnecting; do not spin
                continue
            if not data:
                continue
            if self._on_raw is not None:
                try:
                    self._on_raw(bytes(data))
                except Exception:  # a broken tap must not kill the link
                    _log.exception("on_raw %r failed", self._on_raw)
            try:
                messages = self._mav.parse_buffer(data) or []
            except mavlink.MAVError:
                continue  # robust_parsing makes this rare; a corrupt packet is just dropped
            for msg in messages:
                self._dispatch(msg)

    def _dispatch(self, msg: Message) -> None:
        if msg.get_type() == "BAD_DATA":
            return
        self.messages_received += 1
        if self._tlog is not None:
            self._tlog.write(msg)
        if msg.get_type() == "HEARTBEAT":
            self._on_heartbeat(msg)
        msg_type = msg.get_type()
        for sub in self._subs:
            if sub.types is None or msg_type in sub.types:
                try:
                    sub.callback(msg)
                except Exception:  # one broken subscriber must not kill the link
                    _log.exception("subscriber %r failed on %s", sub.callback, msg_type)

    def _on_heartbeat(self, msg: Message) -> None:
        # Only flight controllers define a vehicle's link; GCSs and companions send MAV_AUTOPILOT_INVALID. A companion
        # shares its flight controller's system id, so only our own (system, component) is ourselves.
        own = (self.source_system, self.source_component)
        if msg.autopilot == mavlink.MAV_AUTOPILOT_INVALID or (msg.get_srcSystem(), msg.get_srcComponent()) == own:
            return
        sysid = msg.get_srcSystem()
        now = self._clock()
        with self._links_changed:
            old = self._links.get(sysid)
            if old is None:
                state, lost = LinkState.CONNECTED, 0
            elif old.state == LinkState.LOST:
                state, lost = LinkState.REGAINED, old.times_lost
            else:
                state, lost = old.state, old.times_lost
            new = VehicleLink(sysid, state, now, msg.autopilot, msg.type, lost)
            self._links[sysid] = new
            self._last_heartbeat[sysid] = msg
            self._links_changed.notify_all()
        if old is None or old.state != state:
            self._notify_link(new)

    def _check_links(self) -> None:
        now = self._clock()
        changed = []
        with self._links_changed:
            for sysid, link in self._links.items():
                if link.state != LinkState.LOST and now - link.last_heartbeat_s > self.lost_after_s:
                    lost = VehicleLink(
                        sysid, LinkState.LOST, link.last_heartbeat_s, link.autopilot, link.vehicle_type,
                        link.times_lost + 1,
                    )  # fmt: skip
                    self._links[sysid] = lost
                    changed.append(lost)
            if changed:
                self._links_changed.notify_all()
        for link in changed:
            self._notify_link(link)

    def _notify_link(self, link: VehicleLink) -> None:
        for callback in self._link_subs:
            try:
                callback(link)
            except Exception:
                _log.exception("link subscriber %r failed", callback)

    def _heartbeat_message(self) -> Message:
        status, custom_mode = mavlink.MAV_STATE_ACTIVE, 0
        if self._heartbeat_status is not None:
            try:
                status, custom_mode = self._heartbeat_status()
            except Exception:  # a broken callback must not silence the heartbeat
                _log.exception("heartbeat_status %r failed", self._heartbeat_status)
                status = mavlink.MAV_STATE_CRITICAL
        return self._mav.heartbeat_encode(self.heartbeat_type, mavlink.MAV_AUTOPILOT_INVALID, 0, custom_mode, status)

    def send_heartbeat(self) -> None:
        """Send our HEARTBEAT now (besides the 1 Hz beat): a component whose state changed says so at once."""
        self.send(self._heartbeat_message())

    def _heartbeat_loop(self, send_heartbeat: bool) -> None:
        next_beat = self._clock()
        while not self._closing.is_set():
            now = self._clock()
            # The heartbeat protocol asks not to beat from a thread blind to the component's health: stop when
            # the receive thread has died.
            if send_heartbeat and now >= next_beat and self._rx.is_alive():
                next_beat = now + HEARTBEAT_PERIOD_S
                # a closing link or a transport that is down: the next beat tries again
                with contextlib.suppress(OSError, LinkError, ValueError, OverflowError):
                    self.send(self._heartbeat_message())
            self._check_links()
            self._closing.wait(0.2)  # link checks 5x per second; LOST is reported within 0.2 s of the limit
