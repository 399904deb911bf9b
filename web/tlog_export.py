"""A .tlog's track: the boat's GLOBAL_POSITION_INT fixes, in the order received, as GPX 1.1 or CSV.

Positions are the flight controller's (the logged system id; any component), lat/lon in degrees from the message's
1e-7 integers, altitude (MSL) in metres from millimetres, ground speed from the NED velocity (cm/s), heading from
``hdg`` (cdeg; 65535 = unknown). A fix at exactly 0, 0 is the "no position yet" a flight controller sends before
its GPS has one, and is left out. Times are the reception times the .tlog holds (UTC).
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from xml.sax.saxutils import escape, quoteattr

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.tlog import iter_records

GPX_NS = "http://www.topografix.com/GPX/1/1"
CREATOR = "usv-shore"
_GPI = mavlink.MAVLink_global_position_int_message
CSV_COLUMNS = ("time_utc", "unix_s", "lat_deg", "lon_deg", "alt_m", "speed_m_s", "heading_deg")


@dataclass(frozen=True)
class TrackPoint:
    time_s: float
    lat_deg: float
    lon_deg: float
    alt_m: float
    speed_m_s: float
    heading_deg: float | None


def track(path: Path, system_id: int) -> Iterator[TrackPoint]:
    """The positions ``system_id`` sent, from the .tlog at ``path``: only GLOBAL_POSITION_INT is decoded (its
    payload, MAVLink 2's trailing zeros restored), the rest skipped by length (``gcs.tlog.iter_records``)."""
    size = _GPI.unpacker.size
    for record in iter_records(path):
        if record.msg_id != mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT or record.system_id != system_id:
            continue
        payload = record.payload
        if len(payload) > size:
            continue  # not the message this id means: corrupt
        _ms, lat_e7, lon_e7, alt_mm, _rel, vx, vy, _vz, hdg = _GPI.unpacker.unpack(payload.ljust(size, b"\0"))
        point = track_point(record.time_s, lat_e7, lon_e7, alt_mm, vx, vy, hdg)
        if point is not None:
            yield point


def track_point(time_s: float, lat_e7: int, lon_e7: int, alt_mm: int, vx_cm_s: int, vy_cm_s: int,
                hdg_cdeg: int) -> TrackPoint | None:  # fmt: skip
    """A GLOBAL_POSITION_INT's fields as a point; None for the "no position yet" 0, 0 and for a corrupt fix."""
    if lat_e7 == 0 and lon_e7 == 0:
        return None
    lat, lon = lat_e7 / 1e7, lon_e7 / 1e7
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
        return None  # corrupt: GPX could not hold it
    return TrackPoint(time_s=time_s, lat_deg=lat, lon_deg=lon if lon < 180.0 else -180.0, alt_m=alt_mm / 1000.0,
                      speed_m_s=math.hypot(vx_cm_s, vy_cm_s) / 100.0,
                      heading_deg=None if hdg_cdeg == 65535 else hdg_cdeg / 100.0)  # fmt: skip


def iso_time(time_s: float) -> str:
    """xsd:dateTime in UTC to the millisecond: 2026-01-15T09:30:00.125Z."""
    return datetime.fromtimestamp(time_s, UTC).isoformat(timespec="milliseconds").replace("+00:00", "Z")


def to_gpx(points: Iterable[TrackPoint], name: str) -> Iterator[str]:
    """GPX 1.1: one track, one segment, a ``trkpt`` (lat, lon; ``ele``, ``time``) per position."""
    yield '<?xml version="1.0" encoding="UTF-8"?>\n'
    yield f'<gpx version="1.1" creator="{CREATOR}" xmlns="{GPX_NS}">\n'
    yield f"<metadata><name>{escape(name)}</name></metadata>\n"
    yield f"<trk><name>{escape(name)}</name><trkseg>\n"
    for p in points:
        yield (f"<trkpt lat={quoteattr(f'{p.lat_deg:.7f}')} lon={quoteattr(f'{p.lon_deg:.7f}')}>"
               f"<ele>{p.alt_m:.3f}</ele><time>{iso_time(p.time_s)}</time></trkpt>\n")  # fmt: skip
    yield "</trkseg></trk>\n</gpx>\n"


def to_csv(points: Iterable[TrackPoint]) -> Iterator[str]:
    """A header line (``CSV_COLUMNS``), then a row per position; an unknown heading is an empty cell."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(CSV_COLUMNS)
    for p in points:
        writer.writerow((iso_time(p.time_s), f"{p.time_s:.6f}", f"{p.lat_deg:.7f}", f"{p.lon_deg:.7f}",
                         f"{p.alt_m:.3f}", f"{p.speed_m_s:.2f}",
                         "" if p.heading_deg is None else f"{p.heading_deg:.2f}"))  # fmt: skip
        if buffer.tell() > 64 * 1024:
            yield buffer.getvalue()
            buffer.seek(0)
            buffer.truncate()
    yield buffer.getvalue()


__all__ = ["CSV_COLUMNS", "GPX_NS", "TrackPoint", "iso_time", "to_csv", "to_gpx", "track", "track_point"]
