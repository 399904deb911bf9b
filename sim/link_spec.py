"""Connection strings of the simulator's links (``udpin:HOST:PORT``, ``tcp:HOST:PORT``, ``/dev/ttyX,BAUD``, see
``sim.links``) parsed into a ``LinkSpec``, without pymavlink: the command line checks ``--link`` before anything heavy
is imported."""

from __future__ import annotations

import enum
from dataclasses import dataclass


class LinkKind(enum.Enum):
    UDP_IN = "udpin"
    UDP_OUT = "udpout"
    TCP_IN = "tcpin"
    TCP_OUT = "tcp"
    SERIAL = "serial"


@dataclass(frozen=True)
class LinkSpec:
    """A parsed connection string."""

    kind: LinkKind
    text: str
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int = 57600

    def __str__(self) -> str:
        return self.text


def parse_link(text: str) -> LinkSpec:
    """Parse a connection string; ValueError naming it and what is wrong."""
    raw = text.strip()
    if not raw:
        raise ValueError(
            "link '' is empty: expected udpin:HOST:PORT, udpout:HOST:PORT, tcpin:HOST:PORT, tcp:HOST:PORT "
            "or a serial device"
        )
    prefix, sep, rest = raw.partition(":")
    kinds = {k.value: k for k in LinkKind if k is not LinkKind.SERIAL}
    kinds["tcpout"] = LinkKind.TCP_OUT
    if sep and prefix in kinds:
        host, sep2, port_text = rest.rpartition(":")
        if not sep2 or not host:
            raise ValueError(f"link {text!r}: expected {prefix}:HOST:PORT")
        try:
            port = int(port_text)
        except ValueError:
            raise ValueError(f"link {text!r}: port {port_text!r} is not an integer") from None
        if not 0 < port < 65536:
            raise ValueError(f"link {text!r}: port {port} is not in 1..65535")
        return LinkSpec(kinds[prefix], raw, host=host, port=port)
    if raw.startswith("/dev/") or raw.upper().startswith("COM"):
        device, _, baud_text = raw.partition(",")
        baud = 57600
        if baud_text:
            try:
                baud = int(baud_text)
            except ValueError:
                raise ValueError(f"link {text!r}: baud rate {baud_text!r} is not an integer") from None
            if baud <= 0:
                raise ValueError(f"link {text!r}: baud rate {baud} must be positive")
        return LinkSpec(LinkKind.SERIAL, raw, device=device, baud=baud)
    raise ValueError(f"link {text!r}: unknown kind {prefix!r}; expected udpin:, udpout:, tcpin:, tcp: or /dev/...")
