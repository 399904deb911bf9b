"""Offline base-map tiles from one setting (``tiles``): an XYZ directory, an MBTiles file or a PMTiles v3 archive.

Each is a ``TileSource``: ``get(z, x, y)`` gives the tile's bytes or None, ``ext`` and ``content_type`` say what the
tiles are. ``open_tiles(path)`` picks the source by what the path is and checks it can be read (a ``TilesError``
naming the setting otherwise), so a bad file is reported at start, not as broken map squares in the field.

- XYZ directory: ``{z}/{x}/{y}.{ext}`` files, as QGIS, gdal2tiles (``--xyz``) or MOBAC write them.
- MBTiles (https://github.com/mapbox/mbtiles-spec): SQLite, table ``tiles(zoom_level, tile_column, tile_row,
  tile_data)``; rows are TMS (row 0 at the south), so ``tile_row = 2**z - 1 - y``. Read-only connections, a small pool
  (a connection is used by one thread at a time).
- PMTiles v3 (https://github.com/protomaps/PMTiles/blob/main/spec/v3/spec.md): a 127-byte header, a root directory,
  leaf directories and tile data in one file; tiles are found by a Hilbert-curve tile id. The decoding is the pure
  functions below (``decode_header``, ``decode_directory``, ``zxy_to_tile_id``, ``find_entry``); the reader does
  positional reads only (``os.pread``: safe from many threads) and caches decoded directories.
"""

from __future__ import annotations

import functools
import gzip
import os
import queue
import re
import sqlite3
import struct
import threading
from bisect import bisect_right
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

MAX_ZOOM = 30  # deeper than any raster tile set; keeps 2**z and the tile ids small

CONTENT_TYPES = {"png": "image/png", "jpg": "image/jpeg", "jpeg": "image/jpeg", "webp": "image/webp",
                 "avif": "image/avif"}  # fmt: skip


class TilesError(ValueError):
    """A tile source that cannot be used; the message names the setting and the file."""


class TileSource(Protocol):
    ext: str  # the extension the page asks for (png, jpg, webp, avif)
    content_type: str

    def get(self, z: int, x: int, y: int) -> bytes | None:
        """The tile at XYZ ``z/x/y`` (y from the north), or None when the source has none there."""
        ...

    def close(self) -> None: ...


def valid_zxy(z: int, x: int, y: int) -> bool:
    return 0 <= z <= MAX_ZOOM and 0 <= x < (1 << z) and 0 <= y < (1 << z)


def _problem(path: Path, why: str) -> TilesError:
    return TilesError(f"tiles {path}: {why} (setting tiles, env USV_SHORE_TILES)")


# ---------------------------------------------------------------- XYZ directory
_TILE_FILE = re.compile(r"\d{1,10}\.(png|jpg|jpeg|webp|avif)")


class XyzDirectory:
    """``{z}/{x}/{y}.{ext}`` files under ``root``; ``ext`` is that of the first tile found (png when empty)."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self.ext = _first_extension(root) or "png"
        self.content_type = CONTENT_TYPES[self.ext]

    def get(self, z: int, x: int, y: int) -> bytes | None:
        try:
            return (self.root / str(z) / str(x) / f"{y}.{self.ext}").read_bytes()
        except (FileNotFoundError, NotADirectoryError, IsADirectoryError):
            return None

    def close(self) -> None:
        pass


def _first_extension(root: Path, budget: int = 200) -> str | None:
    """The extension of a tile under ``root``: a bounded look into the first few z/x folders."""
    looked = 0
    for z_dir in sorted(p for p in root.iterdir() if p.name.isdigit() and p.is_dir()):
        for x_dir in sorted(z_dir.iterdir()):
            for tile in x_dir.iterdir() if x_dir.is_dir() else ():
                match = _TILE_FILE.fullmatch(tile.name)
                if match:
                    return match.group(1)
                looked += 1
                if looked > budget:
                    return None
    return None


# ---------------------------------------------------------------- MBTiles
MBTILES_FORMATS = {"png": "png", "jpg": "jpg", "jpeg": "jpg", "webp": "webp"}


class MBTiles:
    """A raster MBTiles file, read-only, ``pool_size`` connections shared by the threads that read it."""

    def __init__(self, path: Path, pool_size: int = 4) -> None:
        self.path = path
        uri = f"{path.resolve().as_uri()}?mode=ro"
        self._pool: queue.LifoQueue[sqlite3.Connection] = queue.LifoQueue()
        self._all: list[sqlite3.Connection] = []
        try:
            for _ in range(pool_size):
                conn = sqlite3.connect(uri, uri=True, check_same_thread=False)
                self._all.append(conn)
                self._pool.put(conn)
            conn = self._all[0]
            rows = dict(conn.execute("SELECT name, value FROM metadata").fetchall())
            conn.execute("SELECT tile_data FROM tiles LIMIT 1").fetchall()
        except sqlite3.Error as exc:
            self.close()
            raise _problem(path, f"not a readable MBTiles file: {exc}") from None
        fmt = str(rows.get("format", "png")).strip().lower()
        if fmt not in MBTILES_FORMATS:
            self.close()
            raise _problem(path, f"format {fmt!r} is not a raster tile format the map shows (png, jpg, webp)")
        self.ext = MBTILES_FORMATS[fmt]
        self.content_type = CONTENT_TYPES[self.ext]

    def get(self, z: int, x: int, y: int) -> bytes | None:
        conn = self._pool.get(timeout=30.0)  # never long: at most pool_size readers run (web.api.tiles)
        try:
            row = conn.execute("SELECT tile_data FROM tiles WHERE zoom_level = ? AND tile_column = ? AND tile_row = ?",
                               (z, x, (1 << z) - 1 - y)).fetchone()  # fmt: skip
        finally:
            self._pool.put(conn)
        return None if row is None else bytes(row[0])

    def close(self) -> None:
        for conn in self._all:
            conn.close()
        self._all = []


# ---------------------------------------------------------------- PMTiles v3: pure decoding
HEADER_BYTES = 127
COMPRESSION_NONE, COMPRESSION_GZIP = 1, 2
PMTILES_TYPES = {2: "png", 3: "jpg", 4: "webp", 5: "avif"}  # 1 is vector (MVT): not a base map the page can show
_HEADER = struct.Struct("<7sB" + "Q" * 11 + "BBBBBBiiiiBii")
assert _HEADER.size == HEADER_BYTES


@dataclass(frozen=True)
class Header:
    root_offset: int
    root_length: int
    metadata_offset: int
    metadata_length: int
    leaf_offset: int
    leaf_length: int
    data_offset: int
    data_length: int
    addressed_tiles: int
    tile_entries: int
    tile_contents: int
    clustered: bool
    internal_compression: int
    tile_compression: int
    tile_type: int
    min_zoom: int
    max_zoom: int


@dataclass(frozen=True)
class Entry:
    """A directory entry: tiles ``tile_id .. tile_id + run_length - 1`` share the bytes at ``offset``; a run length
    of 0 points to a leaf directory instead."""

    tile_id: int
    offset: int
    length: int
    run_length: int


class PMTilesFormatError(ValueError):
    pass


def decode_header(raw: bytes) -> Header:
    if len(raw) < HEADER_BYTES:
        raise PMTilesFormatError(f"header is {len(raw)} bytes, a PMTiles v3 header is {HEADER_BYTES}")
    fields = _HEADER.unpack(raw[:HEADER_BYTES])
    if fields[0] != b"PMTiles":
        raise PMTilesFormatError("not a PMTiles archive (no 'PMTiles' magic)")
    if fields[1] != 3:
        raise PMTilesFormatError(f"PMTiles version {fields[1]}; only version 3 is read")
    (root_offset, root_length, metadata_offset, metadata_length, leaf_offset, leaf_length, data_offset, data_length,
     addressed, entries, contents) = fields[2:13]
    return Header(root_offset, root_length, metadata_offset, metadata_length, leaf_offset, leaf_length, data_offset,
                  data_length, addressed, entries, contents, clustered=bool(fields[13]),
                  internal_compression=fields[14], tile_compression=fields[15], tile_type=fields[16],
                  min_zoom=fields[17], max_zoom=fields[18])


def read_varint(buf: bytes, pos: int) -> tuple[int, int]:
    """The unsigned LEB128 varint at ``pos`` and the position after it."""
    value = shift = 0
    while True:
        if pos >= len(buf):
            raise PMTilesFormatError("directory ends inside a varint")
        byte = buf[pos]
        pos += 1
        value |= (byte & 0x7F) << shift
        if byte < 0x80:
            return value, pos
        shift += 7
        if shift > 63:
            raise PMTilesFormatError("varint longer than 64 bits")


def decode_directory(buf: bytes) -> list[Entry]:
    """A decompressed directory: the count, then tile-id deltas, run lengths, lengths and offsets, column by column
    (an offset of 0 after the first entry means "right after the previous entry", else it is stored plus one)."""
    count, pos = read_varint(buf, 0)
    if count > len(buf):  # every entry takes at least four bytes; a bigger count is a corrupt directory
        raise PMTilesFormatError(f"directory claims {count} entries in {len(buf)} bytes")
    columns: list[list[int]] = []
    for _ in range(4):
        column = []
        for _ in range(count):
            value, pos = read_varint(buf, pos)
            column.append(value)
        columns.append(column)
    deltas, runs, lengths, raw_offsets = columns
    entries: list[Entry] = []
    tile_id = 0
    for i in range(count):
        tile_id += deltas[i]
        if raw_offsets[i] == 0 and i > 0:
            offset = entries[-1].offset + entries[-1].length
        elif raw_offsets[i] == 0:
            raise PMTilesFormatError("the first directory entry has no offset")
        else:
            offset = raw_offsets[i] - 1
        entries.append(Entry(tile_id, offset, lengths[i], runs[i]))
    return entries


def zxy_to_tile_id(z: int, x: int, y: int) -> int:
    """PMTiles' tile id: the tiles of every zoom below ``z`` ((4**z - 1) / 3), then the Hilbert index of (x, y)."""
    if not valid_zxy(z, x, y):
        raise ValueError(f"no tile {z}/{x}/{y}")
    d = 0
    s = 1 << z >> 1
    while s > 0:
        rx = 1 if x & s else 0
        ry = 1 if y & s else 0
        d += s * s * ((3 * rx) ^ ry)
        if ry == 0:  # rotate the quadrant
            if rx == 1:
                x, y = s - 1 - (x & (s - 1)), s - 1 - (y & (s - 1))
            x, y = y, x
        s >>= 1
    return ((1 << 2 * z) - 1) // 3 + d


def tile_id_to_zxy(tile_id: int) -> tuple[int, int, int]:
    """The inverse of ``zxy_to_tile_id``."""
    z = 0
    while ((1 << 2 * (z + 1)) - 1) // 3 <= tile_id:
        z += 1
        if z > MAX_ZOOM:
            raise ValueError(f"tile id {tile_id} is beyond zoom {MAX_ZOOM}")
    d = tile_id - ((1 << 2 * z) - 1) // 3
    x = y = 0
    s = 1
    while s < (1 << z):
        rx = 1 & (d // 2)
        ry = 1 & (d ^ rx)
        if ry == 0:
            if rx == 1:
                x, y = s - 1 - x, s - 1 - y
            x, y = y, x
        x += s * rx
        y += s * ry
        d //= 4
        s <<= 1
    return z, x, y


def find_entry(entries: list[Entry], tile_id: int) -> Entry | None:
    """The entry covering ``tile_id``: a tile run holding it, or the leaf directory that may (run length 0)."""
    i = bisect_right([e.tile_id for e in entries], tile_id) - 1
    if i < 0:
        return None
    entry = entries[i]
    if entry.run_length == 0 or tile_id < entry.tile_id + entry.run_length:
        return entry
    return None


def decompress(data: bytes, compression: int, what: str) -> bytes:
    if compression in (0, COMPRESSION_NONE):  # 0 is "unknown": taken as none
        return data
    if compression == COMPRESSION_GZIP:
        try:
            return gzip.decompress(data)
        except (OSError, EOFError) as exc:
            raise PMTilesFormatError(f"{what}: bad gzip data: {exc}") from None
    raise PMTilesFormatError(f"{what}: compression {compression} is not supported (only none and gzip)")


# ---------------------------------------------------------------- PMTiles v3: the reader
MAX_DEPTH = 4  # root, then leaves: the spec's writers use one level of leaves; a loop in a bad file ends here


class PMTiles:
    def __init__(self, path: Path) -> None:
        self.path = path
        try:
            self._fd = os.open(path, os.O_RDONLY)
        except OSError as exc:
            raise _problem(path, f"cannot open: {exc.strerror or exc}") from None
        self._lock = threading.Lock()
        try:
            self.header = decode_header(os.pread(self._fd, HEADER_BYTES, 0))
            kind = PMTILES_TYPES.get(self.header.tile_type)
            if kind is None:
                raise PMTilesFormatError(f"tile type {self.header.tile_type} is not a raster format the map shows "
                                         "(png, jpeg, webp, avif)")  # fmt: skip
            if self.header.tile_compression not in (0, COMPRESSION_NONE):
                raise PMTilesFormatError(f"tiles compressed with {self.header.tile_compression}: raster tiles are "
                                         "stored uncompressed")  # fmt: skip
            self._root = self._directory(self.header.root_offset, self.header.root_length)
        except (PMTilesFormatError, OSError) as exc:
            os.close(self._fd)
            raise _problem(path, str(exc)) from None
        self.ext = kind
        self.content_type = CONTENT_TYPES[kind]

    def _read(self, offset: int, length: int) -> bytes:
        data = os.pread(self._fd, length, offset)
        if len(data) != length:
            raise PMTilesFormatError(f"{length} bytes at {offset} run past the end of the file")
        return data

    @functools.lru_cache(maxsize=256)  # noqa: B019 - one reader per app; the cache lives as long as the file is open
    def _directory(self, offset: int, length: int) -> list[Entry]:
        raw = self._read(offset, length)
        return decode_directory(decompress(raw, self.header.internal_compression, f"directory at {offset}"))

    def get(self, z: int, x: int, y: int) -> bytes | None:
        if not (self.header.min_zoom <= z <= self.header.max_zoom) or not valid_zxy(z, x, y):
            return None
        tile_id = zxy_to_tile_id(z, x, y)
        entries = self._root
        for _ in range(MAX_DEPTH):
            entry = find_entry(entries, tile_id)
            if entry is None:
                return None
            if entry.run_length > 0:
                return self._read(self.header.data_offset + entry.offset, entry.length)
            with self._lock:  # lru_cache is thread-safe, but two threads would both decode the same leaf
                entries = self._directory(self.header.leaf_offset + entry.offset, entry.length)
        return None

    def close(self) -> None:
        self._directory.cache_clear()
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1


# ---------------------------------------------------------------- the setting
def open_tiles(path: Path) -> TileSource:
    """The source for the ``tiles`` setting: a directory, ``.mbtiles`` or ``.pmtiles``; TilesError when unusable."""
    if not path.exists():
        raise _problem(path, "no such file or directory")
    if path.is_dir():
        try:
            return XyzDirectory(path)
        except OSError as exc:
            raise _problem(path, f"cannot read the directory: {exc.strerror or exc}") from None
    suffix = path.suffix.lower()
    if not os.access(path, os.R_OK):
        raise _problem(path, "not readable by this user")
    if suffix == ".mbtiles":
        return MBTiles(path)
    if suffix == ".pmtiles":
        return PMTiles(path)
    raise _problem(path, "not a tile directory, .mbtiles or .pmtiles file")


__all__ = ["CONTENT_TYPES", "MBTiles", "PMTiles", "TileSource", "TilesError", "XyzDirectory", "decode_directory",
           "decode_header", "find_entry", "open_tiles", "tile_id_to_zxy", "valid_zxy", "zxy_to_tile_id"]  # fmt: skip
