"""A companion log as one bundle for the MAVLink log download: packed and read back, its size known from the files'
sizes alone, and every way a transfer can go wrong (cut, a byte changed, bytes of another log, no header) refused
with what differs named."""

from __future__ import annotations

import pytest

from usvcore.engagement_bundle import HEADER_MAX, bundle_size, pack, parse_header, unpack

NAME = "engagement-20260115-093000-12"
CSV = b"wall_time_s,x\n1.0,2\n" * 50
META = b'{"backend": "yaw-rate"}\n'


@pytest.mark.parametrize("sidecar", [META, None])
def test_packed_and_read_back(sidecar: bytes | None):
    data = pack(NAME, CSV, sidecar)
    header, csv, meta = unpack(data)
    assert (header.name, csv, meta) == (NAME, CSV, sidecar)
    assert header.header_bytes <= HEADER_MAX and header.total_bytes == len(data)
    assert len(data) == bundle_size(NAME, len(CSV), None if sidecar is None else len(sidecar))
    assert parse_header(data[:HEADER_MAX]) == header  # the first bytes say all about it


def test_a_bad_transfer_is_refused_naming_what_differs():
    data = pack(NAME, CSV, META)
    header = parse_header(data)
    with pytest.raises(ValueError, match=rf"bundle {NAME}: {len(data) - 1} bytes, its header says {len(data)}"):
        unpack(data[:-1])
    changed = bytearray(data)
    changed[header.header_bytes + 5] ^= 0x01
    with pytest.raises(ValueError, match="the CSV's SHA-256 differs from its header's"):
        unpack(bytes(changed))
    changed = bytearray(data)
    changed[-2] ^= 0x01
    with pytest.raises(ValueError, match="the sidecar's SHA-256 differs"):
        unpack(bytes(changed))
    other = pack(NAME, CSV.replace(b"2", b"3"), META)
    with pytest.raises(ValueError, match="SHA-256 differs"):
        unpack(data[: header.header_bytes] + other[header.header_bytes :])
    with pytest.raises(ValueError, match="no header line in the first"):
        parse_header(CSV[:100].replace(b"\n", b" "))
    with pytest.raises(ValueError, match="not a companion log's header"):
        parse_header(b"usv-engagement-log 2 whatever\n")
    with pytest.raises(ValueError, match="is not a companion log's"):
        pack("../etc/passwd", CSV, None)
