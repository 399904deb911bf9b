"""One companion engagement log (its CSV and JSON sidecar) as one byte string, for the MAVLink log download
(LOG_REQUEST_LIST / LOG_REQUEST_DATA / LOG_DATA, as ArduPilot's dataflash logs): the companion serves each log as a
bundle, the shore app checks it whole before keeping it. Pure (no I/O).

A bundle is a one-line ASCII header, then the CSV's bytes, then the sidecar's::

    usv-engagement-log 1 <name> <csv bytes> <sidecar bytes|-1> <sha256 of the CSV> <sha256 of the sidecar|->\\n

``name`` is the companion's file stem (``engagement-<UTC date-time>-<n>``). The header fits in the first
``HEADER_MAX`` bytes, so a reader can fetch those first and learn the log's name and digest before deciding to fetch
the rest. The lengths and SHA-256 digests let a transfer that lost, cut or mixed bytes be refused as a whole (a LOG_DATA
carries no checksum of the file; MAVLink's CRC-16 and the link's signature guard each packet only).
"""

from __future__ import annotations

import hashlib
import re
from dataclasses import dataclass

MAGIC = "usv-engagement-log 1"
#: the most bytes a header takes (its newline included)
HEADER_MAX = 256
_NAME = r"engagement-\d{8}-\d{6}-\d{1,6}"
_HEADER = re.compile(rf"{MAGIC} (?P<name>{_NAME}) (?P<csv>\d{{1,10}}) (?P<sidecar>-1|\d{{1,10}}) "
                     r"(?P<csv_sha>[0-9a-f]{64}) (?P<sidecar_sha>-|[0-9a-f]{64})\n")  # fmt: skip


@dataclass(frozen=True)
class BundleHeader:
    name: str
    csv_bytes: int
    sidecar_bytes: int | None
    csv_sha256: str
    sidecar_sha256: str | None
    header_bytes: int

    @property
    def total_bytes(self) -> int:
        return self.header_bytes + self.csv_bytes + (self.sidecar_bytes or 0)


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def pack(name: str, csv: bytes, sidecar: bytes | None) -> bytes:
    """The bundle of one log. ValueError for a name that is not a companion log's."""
    if re.fullmatch(_NAME, name) is None:
        raise ValueError(f"name: {name!r} is not a companion log's (engagement-YYYYMMDD-HHMMSS-N)")
    header = (f"{MAGIC} {name} {len(csv)} {-1 if sidecar is None else len(sidecar)} {_sha(csv)} "
              f"{'-' if sidecar is None else _sha(sidecar)}\n").encode("ascii")  # fmt: skip
    return header + csv + (sidecar or b"")


def parse_header(data: bytes) -> BundleHeader:
    """The header at the start of ``data`` (at least its first line). ValueError saying what is wrong."""
    end = data.find(b"\n", 0, HEADER_MAX)
    if end < 0:
        raise ValueError(f"bundle: no header line in the first {min(len(data), HEADER_MAX)} bytes")
    match = _HEADER.fullmatch(data[: end + 1].decode("ascii", "replace"))
    if match is None:
        raise ValueError(f"bundle: not a companion log's header: {data[: min(end, 80)]!r}")
    sidecar = int(match["sidecar"])
    return BundleHeader(name=match["name"], csv_bytes=int(match["csv"]), sidecar_bytes=None if sidecar < 0 else sidecar,
                        csv_sha256=match["csv_sha"], sidecar_sha256=None if sidecar < 0 else match["sidecar_sha"],
                        header_bytes=end + 1)  # fmt: skip


def unpack(data: bytes) -> tuple[BundleHeader, bytes, bytes | None]:
    """(header, CSV, sidecar) of a whole bundle, its lengths and digests checked. ValueError naming what differs."""
    header = parse_header(data)
    if len(data) != header.total_bytes:
        raise ValueError(f"bundle {header.name}: {len(data)} bytes, its header says {header.total_bytes}")
    csv = data[header.header_bytes : header.header_bytes + header.csv_bytes]
    sidecar = None if header.sidecar_bytes is None else data[header.header_bytes + header.csv_bytes :]
    if _sha(csv) != header.csv_sha256:
        raise ValueError(f"bundle {header.name}: the CSV's SHA-256 differs from its header's (corrupt transfer)")
    if sidecar is not None and _sha(sidecar) != header.sidecar_sha256:
        raise ValueError(f"bundle {header.name}: the sidecar's SHA-256 differs from its header's (corrupt transfer)")
    return header, csv, sidecar


def bundle_size(name: str, csv_bytes: int, sidecar_bytes: int | None) -> int:
    """The size of the bundle of a log whose files have these sizes (without reading them: a header's digests
    are always 64 hex digits)."""
    header = f"{MAGIC} {name} {csv_bytes} {-1 if sidecar_bytes is None else sidecar_bytes} {'0' * 64} "
    return len(header) + (2 if sidecar_bytes is None else 65) + csv_bytes + (sidecar_bytes or 0)


def csv_sha256(csv: bytes) -> str:
    """The digest a header gives for this CSV (to tell whether a stored log is the same)."""
    return _sha(csv)


__all__ = ["HEADER_MAX", "MAGIC", "BundleHeader", "bundle_size", "csv_sha256", "pack", "parse_header", "unpack"]
