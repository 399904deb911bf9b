"""The offline base map (``web.tiles``, ``/tiles``): XYZ directories, MBTiles (TMS rows flipped) and PMTiles v3."""

from __future__ import annotations

import gzip
import subprocess
import sys
from pathlib import Path

import httpx
import pytest
from hypothesis import given
from hypothesis import strategies as st

from tests.web.conftest import log_in, make_client
from tests.web.shore import start_shore
from tests.web.tile_files import (
    colour_of,
    encode_directory,
    hilbert_tile_id,
    png,
    row_colour,
    write_mbtiles,
    write_pmtiles,
)
from web.settings import SettingsError, load_settings
from web.tiles import (
    PMTiles,
    PMTilesFormatError,
    TilesError,
    decode_directory,
    find_entry,
    open_tiles,
    tile_id_to_zxy,
    zxy_to_tile_id,
)


# ---------------------------------------------------------------- pure PMTiles decoding
def test_tile_ids_follow_the_spec():
    assert [zxy_to_tile_id(0, 0, 0), zxy_to_tile_id(1, 0, 0), zxy_to_tile_id(1, 0, 1), zxy_to_tile_id(1, 1, 1),
            zxy_to_tile_id(1, 1, 0), zxy_to_tile_id(2, 0, 0)] == [0, 1, 2, 3, 4, 5]  # fmt: skip
    assert zxy_to_tile_id(12, 3423, 1763) == 19078479  # the spec's reference implementation's value
    with pytest.raises(ValueError, match="no tile 3/8/0"):
        zxy_to_tile_id(3, 8, 0)


@given(st.integers(0, 26).flatmap(lambda z: st.tuples(st.just(z), st.integers(0, 2**z - 1), st.integers(0, 2**z - 1))))
def test_tile_ids_round_trip_and_match_an_independent_writer(zxy):
    tile_id = zxy_to_tile_id(*zxy)
    assert tile_id == hilbert_tile_id(*zxy)
    assert tile_id_to_zxy(tile_id) == zxy


def test_directories_decode_runs_and_contiguous_offsets():
    entries = [(5, 0, 10, 1), (6, 10, 20, 3), (40, 0, 10, 1), (41, 30, 7, 0)]  # 10..30 follows on; 0 is repeated
    decoded = decode_directory(encode_directory(entries))
    assert [(e.tile_id, e.offset, e.length, e.run_length) for e in decoded] == entries
    assert find_entry(decoded, 8) == decoded[1]  # inside the run 6, 7, 8
    assert find_entry(decoded, 9) is None and find_entry(decoded, 4) is None
    assert find_entry(decoded, 1000) == decoded[3]  # a leaf (run length 0) covers everything after it
    with pytest.raises(PMTilesFormatError, match="varint"):
        decode_directory(encode_directory(entries)[:-1] + b"\x80")


def _tiles(max_zoom: int) -> dict[tuple[int, int, int], bytes]:
    return {(z, x, y): png((10 * z, x * 30 % 256, y * 30 % 256)) for z in range(max_zoom + 1)
            for x in range(2**z) for y in range(2**z)}  # fmt: skip


@pytest.mark.parametrize("leaf_size", [None, 7])
def test_pmtiles_reads_every_tile_back(tmp_path: Path, leaf_size):
    tiles = _tiles(3)
    del tiles[(3, 5, 2)]  # a hole
    tiles.update({(3, 0, y): png((1, 2, 3)) for y in range(2)})  # equal neighbours on the curve: one run
    path = tmp_path / "lake.pmtiles"
    write_pmtiles(path, tiles, leaf_size=leaf_size)
    source = open_tiles(path)
    try:
        assert isinstance(source, PMTiles) and (source.ext, source.content_type) == ("png", "image/png")
        if leaf_size is None:
            assert any(e.run_length > 1 for e in source._root)
        else:
            assert all(e.run_length == 0 for e in source._root)
        for (z, x, y), data in tiles.items():
            assert source.get(z, x, y) == data, (z, x, y)
        assert source.get(3, 5, 2) is None and source.get(4, 0, 0) is None and source.get(2, 4, 0) is None
    finally:
        source.close()


def test_bad_pmtiles_archives_are_refused_naming_the_setting(tmp_path: Path):
    path = tmp_path / "x.pmtiles"
    path.write_bytes(b"not a tile archive at all" * 10)
    with pytest.raises(TilesError, match=r"tiles .*x.pmtiles: not a PMTiles archive .*setting tiles, env USV_SHORE"):
        open_tiles(path)
    write_pmtiles(path, _tiles(1), tile_type=1)
    with pytest.raises(TilesError, match="tile type 1 is not a raster format"):
        open_tiles(path)
    write_pmtiles(path, _tiles(1))
    raw = bytearray(path.read_bytes())
    raw[127:140] = b"\x00" * 13  # the root directory's gzip stream broken
    path.write_bytes(bytes(raw))
    with pytest.raises(TilesError, match="bad gzip data"):
        open_tiles(path)
    path.write_bytes(path.read_bytes()[:100])
    with pytest.raises(TilesError, match="header is 100 bytes"):
        open_tiles(path)


# ---------------------------------------------------------------- settings and start-up
def test_tiles_setting_old_name_and_environment(tmp_path: Path, monkeypatch):
    assert load_settings(tiles_dir=tmp_path).tiles == tmp_path
    assert load_settings(tiles_dir=tmp_path).tiles_dir is None  # one name used by the app
    with pytest.raises(SettingsError, match="tiles .* and tiles_dir .* differ"):
        load_settings(tiles=tmp_path / "a", tiles_dir=tmp_path / "b")
    monkeypatch.setenv("USV_SHORE_TILES", str(tmp_path / "lake.mbtiles"))
    assert load_settings().tiles == tmp_path / "lake.mbtiles"


@pytest.mark.parametrize("what", ["missing", "garbage", "vector", "suffix"])
def test_a_bad_tiles_file_stops_the_app_at_start_naming_the_setting(tmp_path: Path, what):
    path = {"missing": tmp_path / "gone.mbtiles", "garbage": tmp_path / "g.mbtiles",
            "vector": tmp_path / "v.mbtiles", "suffix": tmp_path / "lake.zip"}[what]  # fmt: skip
    if what in ("garbage", "suffix"):
        path.write_bytes(b"PK\x03\x04 something else entirely" * 100)
    if what == "vector":
        write_mbtiles(path, {(0, 0, 0): gzip.compress(b"mvt")}, fmt="pbf")
    config = tmp_path / "shore.toml"
    config.write_text(f'tiles = "{path}"\nadmin_password = "long-enough-pw"\n')
    r = subprocess.run([sys.executable, "-m", "web", "--config", str(config), "--db", str(tmp_path / "s.sqlite3"),
                        "--port", "0"], capture_output=True, text=True, timeout=60)  # fmt: skip
    assert r.returncode == 1, r.stderr
    why = {"missing": "no such file", "garbage": "not a readable MBTiles file",
           "vector": "format 'pbf' is not a raster", "suffix": "not a tile directory, .mbtiles or .pmtiles"}[what]
    assert f"usv-shore: tiles {path}: {why}" in r.stderr and "USV_SHORE_TILES" in r.stderr, r.stderr


# ---------------------------------------------------------------- served by the app
def test_mbtiles_rows_are_flipped_through_a_real_app_process(tmp_path: Path):
    # every tile of zooms 0-3 coloured by its zoom and TMS row; zoom 4 has one tile only
    stored = {(z, x, r): png(row_colour(z, r)) for z in range(4) for x in range(2**z) for r in range(2**z)}
    stored[(4, 3, 12)] = png(row_colour(4, 12))
    path = tmp_path / "lake.mbtiles"
    write_mbtiles(path, stored)
    config = tmp_path / "shore.toml"
    config.write_text(f'tiles = "{path}"\n')
    with start_shore(tmp_path / "s.sqlite3", [], extra=["--config", str(config)]) as shore, \
            httpx.Client(base_url=shore.url, timeout=30.0) as web:  # fmt: skip
        for z, x, y in [(0, 0, 0), (1, 0, 0), (1, 1, 1), (2, 3, 0), (3, 2, 6), (3, 7, 7)]:
            r = web.get(f"/tiles/{z}/{x}/{y}.png")
            assert r.status_code == 200 and r.headers["content-type"] == "image/png", (z, x, y, r.text)
            assert colour_of(r.content) == row_colour(z, 2**z - 1 - y), (z, x, y)  # XYZ y 0 is TMS row 2^z-1
            assert r.headers["cache-control"].startswith("public, max-age=") and r.headers["etag"]
        assert colour_of(web.get("/tiles/4/3/3.png").content) == row_colour(4, 12)
        etag = web.get("/tiles/3/2/6.png").headers["etag"]
        again = web.get("/tiles/3/2/6.png", headers={"If-None-Match": etag})
        assert again.status_code == 304 and not again.content
        other = web.get("/tiles/3/2/5.png", headers={"If-None-Match": etag})
        assert other.status_code == 200  # a different tile, a different ETag
        for unknown in ("/tiles/4/0/0.png", "/tiles/5/1/1.png", "/tiles/1/2/0.png", "/tiles/1/0/2.png",
                        "/tiles/0/0/0.jpg", "/tiles/0/0/zero.png", "/tiles/99/0/0.png"):  # fmt: skip
            assert web.get(unknown).status_code == 404, unknown
        assert web.get("/tiles/a/0/0.png").status_code == 422
        assert web.get("/tiles/0/-1/0.png").status_code == 422
        csp = web.get("/tiles/0/0/0.png").headers["content-security-policy"]
        assert "img-src 'self'" in csp  # the page may show the app's own /tiles
        login = web.post("/api/auth/login", json={"username": "admin", "password": "shore-test-password"})
        assert login.status_code == 200
        assert web.get("/api/config").json()["tile_url"] == "/tiles/{z}/{x}/{y}.png"


def test_pmtiles_jpeg_archive_served_and_announced(tmp_path: Path):
    path = tmp_path / "lake.pmtiles"
    write_pmtiles(path, {(0, 0, 0): b"\xff\xd8 jpeg 0", (1, 1, 0): b"\xff\xd8 jpeg 1"}, tile_type=3)
    with make_client(tmp_path / "t.sqlite3", tiles=path) as c:
        r = c.get("/tiles/1/1/0.jpg")
        assert (r.status_code, r.headers["content-type"], r.content) == (200, "image/jpeg", b"\xff\xd8 jpeg 1")
        assert c.get("/tiles/1/0/0.jpg").status_code == 404 and c.get("/tiles/1/1/0.png").status_code == 404
        log_in(c)
        assert c.get("/api/config").json()["tile_url"] == "/tiles/{z}/{x}/{y}.jpg"


def test_xyz_directory_by_either_name(tmp_path: Path):
    (tmp_path / "xyz" / "2" / "1").mkdir(parents=True)
    (tmp_path / "xyz" / "2" / "1" / "3.webp").write_bytes(b"RIFF webp tile")
    for name in ("tiles", "tiles_dir"):
        setting: dict[str, object] = {name: tmp_path / "xyz"}
        with make_client(tmp_path / f"{name}.sqlite3", None, **setting) as c:
            r = c.get("/tiles/2/1/3.webp")
            assert (r.status_code, r.headers["content-type"], r.content) == (200, "image/webp", b"RIFF webp tile")
            assert c.get("/tiles/2/1/2.webp").status_code == 404 and c.get("/tiles/2/1/3.png").status_code == 404
            log_in(c)
            assert c.get("/api/config").json()["tile_url"] == "/tiles/{z}/{x}/{y}.webp"
