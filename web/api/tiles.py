"""The offline base map: ``GET /tiles/{z}/{x}/{y}.{ext}`` from the ``tiles`` setting's source (``web.tiles``).

Reads run in a small pool of the tiles' own (a map page asks for dozens of tiles at once; they never take the threads
the rest of the app uses, nor block the event loop). Answers carry Cache-Control and a strong ETag (a hash of the
tile), and ``If-None-Match`` gets a 304. No tile there, or a z/x/y outside the tile grid: 404; a z or x that is not a
number: 422. Like ``/static``, tiles need no login (the page shows them only to a logged-in user anyway).
"""

from __future__ import annotations

import asyncio
import hashlib
import re
from concurrent.futures import ThreadPoolExecutor

from fastapi import APIRouter, Path, Request, Response

from web.tiles import TileSource, valid_zxy

router = APIRouter(tags=["tiles"])

POOL_THREADS = 4  # the MBTiles pool's size too: a reader never waits for a connection
CACHE_CONTROL = "public, max-age=3600"  # a file swapped for a new one (and the app restarted) shows within an hour
_NAME = re.compile(r"(\d{1,10})\.([a-z]{3,4})")


class TileReader:
    """A tile source and the threads that read it (``app.state.tiles``)."""

    def __init__(self, source: TileSource) -> None:
        self.source = source
        self.pool = ThreadPoolExecutor(max_workers=POOL_THREADS, thread_name_prefix="tiles")

    @property
    def url(self) -> str:
        return f"/tiles/{{z}}/{{x}}/{{y}}.{self.source.ext}"

    async def get(self, z: int, x: int, y: int) -> bytes | None:
        return await asyncio.get_running_loop().run_in_executor(self.pool, self.source.get, z, x, y)

    def close(self) -> None:
        self.pool.shutdown(wait=True, cancel_futures=True)
        self.source.close()


def _not_found(what: str) -> Response:
    return Response(f"no tile {what}\n", status_code=404, media_type="text/plain")


@router.get("/tiles/{z}/{x}/{name}", include_in_schema=False)
async def tile(request: Request, z: int = Path(ge=0, le=1000), x: int = Path(ge=0),
               name: str = Path(max_length=20)) -> Response:  # fmt: skip
    reader: TileReader | None = getattr(request.app.state, "tiles", None)
    match = _NAME.fullmatch(name)
    if reader is None or match is None:
        return _not_found(f"{z}/{x}/{name}")
    y, ext = int(match.group(1)), match.group(2)
    if ext != reader.source.ext or not valid_zxy(z, x, y):
        return _not_found(f"{z}/{x}/{name}")
    data = await reader.get(z, x, y)
    if data is None:
        return _not_found(f"{z}/{x}/{name}")
    etag = f'"{hashlib.blake2b(data, digest_size=16).hexdigest()}"'
    headers = {"Cache-Control": CACHE_CONTROL, "ETag": etag}
    if etag in (t.strip() for t in request.headers.get("if-none-match", "").split(",")):
        return Response(status_code=304, headers=headers)
    return Response(data, media_type=reader.source.content_type, headers=headers)
