"""Tile files for the tests, written as the formats' specs say (independently of ``web.tiles``' reader):
tiny solid-colour PNGs, an MBTiles file (TMS rows) and a PMTiles v3 archive (with leaf directories when asked)."""

from __future__ import annotations

import gzip
import io
import json
import sqlite3
import struct
from pathlib import Path

from PIL import Image


def png(rgb: tuple[int, int, int], size: int = 8) -> bytes:
    out = io.BytesIO()
    Image.new("RGB", (size, size), rgb).save(out, format="PNG")
    return out.getvalue()


def colour_of(data: bytes) -> tuple[int, int, int]:
    with Image.open(io.BytesIO(data)) as image:
        r, g, b = image.convert("RGB").getpixel((0, 0))  # type: ignore[misc]  # Pillow types a pixel as float | tuple
        return (r, g, b)


def row_colour(z: int, tms_row: int) -> tuple[int, int, int]:
    """A colour that names its zoom and TMS row."""
    return (40 + 10 * z, 20 * tms_row % 256, 200)


def write_mbtiles(path: Path, tiles: dict[tuple[int, int, int], bytes], fmt: str = "png") -> None:
    """``tiles`` by (z, column, TMS row), as MBTiles stores them."""
    with sqlite3.connect(path) as db:
        db.execute("CREATE TABLE metadata (name TEXT, value TEXT)")
        db.execute("CREATE TABLE tiles (zoom_level INTEGER, tile_column INTEGER, tile_row INTEGER, tile_data BLOB)")
        db.execute("CREATE UNIQUE INDEX tile_index ON tiles (zoom_level, tile_column, tile_row)")
        db.executemany("INSERT INTO metadata VALUES (?, ?)", [("name", "test lake"), ("format", fmt),
                                                                ("type", "baselayer")])  # fmt: skip
        db.executemany("INSERT INTO tiles VALUES (?, ?, ?, ?)", [(z, x, r, d) for (z, x, r), d in tiles.items()])
    sqlite3.connect(path).close()


# ---------------------------------------------------------------- PMTiles v3 writer
def hilbert_tile_id(z: int, x: int, y: int) -> int:
    """The spec's tile id, written out the way the spec's reference does (rotating with the full size n)."""
    n = 1 << z
    d = 0
    s = n // 2
    while s > 0:
        rx = 1 if (x & s) > 0 else 0
        ry = 1 if (y & s) > 0 else 0
        d += s * s * ((3 * rx) ^ ry)
        if ry == 0:
            if rx == 1:
                x, y = n - 1 - x, n - 1 - y
            x, y = y, x
        s //= 2
    return sum(4**i for i in range(z)) + d


def _varint(value: int) -> bytes:
    out = bytearray()
    while True:
        byte = value & 0x7F
        value >>= 7
        if value:
            out.append(byte | 0x80)
        else:
            out.append(byte)
            return bytes(out)


def encode_directory(entries: list[tuple[int, int, int, int]]) -> bytes:
    """(tile_id, offset, length, run_length) sorted by tile id, in the spec's columns."""
    out = bytearray(_varint(len(entries)))
    last = 0
    for tile_id, _, _, _ in entries:
        out += _varint(tile_id - last)
        last = tile_id
    for _, _, _, run in entries:
        out += _varint(run)
    for _, _, length, _ in entries:
        out += _varint(length)
    for i, (_, offset, _, _) in enumerate(entries):
        contiguous = i > 0 and offset == entries[i - 1][1] + entries[i - 1][2]
        out += _varint(0 if contiguous else offset + 1)
    return bytes(out)


def write_pmtiles(path: Path, tiles: dict[tuple[int, int, int], bytes], *, leaf_size: int | None = None,
                  tile_type: int = 2) -> None:  # fmt: skip
    """``tiles`` by XYZ (z, x, y). Equal tiles next to each other on the curve share one run-length entry; with
    ``leaf_size`` the entries go into leaf directories of that many entries and the root points to them."""
    by_id = sorted((hilbert_tile_id(*zxy), data) for zxy, data in tiles.items())
    data_section = bytearray()
    offsets: dict[bytes, int] = {}
    entries: list[list[int]] = []
    last_data = None
    for tile_id, data in by_id:
        if entries and entries[-1][0] + entries[-1][3] == tile_id and data == last_data:
            entries[-1][3] += 1  # the same bytes again, next on the curve: a longer run
            continue
        if data not in offsets:
            offsets[data] = len(data_section)
            data_section += data
        entries.append([tile_id, offsets[data], len(data), 1])
        last_data = data
    flat = [(e[0], e[1], e[2], e[3]) for e in entries]
    leaves = bytearray()
    if leaf_size is None:
        root = gzip.compress(encode_directory(flat))
    else:
        pointers = []
        for start in range(0, len(flat), leaf_size):
            chunk = flat[start:start + leaf_size]
            leaf = gzip.compress(encode_directory(chunk))
            pointers.append((chunk[0][0], len(leaves), len(leaf), 0))
            leaves += leaf
        root = gzip.compress(encode_directory(pointers))
    metadata = gzip.compress(json.dumps({"name": "test lake"}).encode())
    root_offset = 127
    metadata_offset = root_offset + len(root)
    leaf_offset = metadata_offset + len(metadata)
    data_offset = leaf_offset + len(leaves)
    zooms = [z for z, _, _ in tiles]
    header = b"PMTiles" + struct.pack(
        "<B11QBBBBBBiiiiBii", 3, root_offset, len(root), metadata_offset, len(metadata), leaf_offset, len(leaves),
        data_offset, len(data_section), len(tiles), len(entries), len(offsets), 1, 2, 1, tile_type, min(zooms),
        max(zooms), -1800000000, -850000000, 1800000000, 850000000, min(zooms), 0, 0,
    )  # fmt: skip
    assert len(header) == 127
    path.write_bytes(header + root + metadata + bytes(leaves) + bytes(data_section))
