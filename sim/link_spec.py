"""Connection strings of the simulator's links (``udpin:HOST:PORT``, ``tcp:HOST:PORT``, ``/dev/ttyX,BAUD``, see
``sim.links``) parsed into a ``LinkSpec``, without pymavlink: the command line checks ``--link`` before anything heavy
is imported.

Any link may end in ``,radio=sik`` or ``,radio=sik:NAME=VALUE,...`` (everything after ``radio=`` is the radio's, see
``sim.radio_model.parse_radio``): the link then runs through a simulated SiK radio pair."""

from __future__ import annotations

import enum
from dataclasses import dataclass

from sim.radio_model import RadioParams, parse_radio

RADIO_OPTION = "radio="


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
    radio: RadioParams | None = None  # a simulated radio on this link

    def __str__(self) -> str:
        return self.text


def parse_link(text: str) -> LinkSpec:
    """Parse a connection string; ValueError naming it and what is wrong."""
    raw = text.strip()
    address, sep, radio_text = raw.partition("," + RADIO_OPTION)
    if sep:
        try:
            radio = parse_radio(radio_text)
        except ValueError as exc:
            raise ValueError(f"link {text!r}: {exc}") from None
        spec = parse_link(address)
        return LinkSpec(spec.kind, raw, host=spec.host, port=spec.port, device=spec.device, baud=spec.baud,
                        radio=radio)  # fmt: skip
    if raw.startswith(RADIO_OPTION):
        raise ValueError(f"link {text!r}: {RADIO_OPTION}... follows an address (udpin:HOST:PORT,radio=sik)")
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
        if "," in port_text:
            option = port_text.partition(",")[2]
            raise ValueError(f"link {text!r}: unknown option {option!r}; the only option is radio=sik[:NAME=VALUE,...]")
        try:
            port = int(port_text)
        except ValueError:
            raise ValueError(f"link {text!r}: port {port_text!r} is not an integer") from None
        if not 0 < port < 65536:
            raise ValueError(f"link {text!r}: port {port} is not in 1..65535")
        return LinkSpec(kinds[prefix], raw, host=host, port=port)
    if raw.startswith("/dev/") or raw.upper().startswith("COM"):
        device, _, baud_text = raw.partition(",")
        if "," in baud_text:
            option = baud_text.partition(",")[2]
            raise ValueError(f"link {text!r}: unknown option {option!r}; the only option is radio=sik[:NAME=VALUE,...]")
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
