"""The survey's area from GeoJSON: the polygons of a Polygon, MultiPolygon, Feature or FeatureCollection (lon/lat
as GeoJSON orders them), each refused with a ``SurveyError`` naming the field path when it is not a simple polygon
of finite positions."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from shapely.geometry import Polygon
from shapely.validation import explain_validity

from gcs.errors import SurveyError
from usvcore.geo import check_lat_lon


def parse_area(obj: Any, name: str = "area") -> list[Polygon]:
    """The polygons (lon/lat degrees, shapely) of a GeoJSON Polygon, MultiPolygon, Feature or FeatureCollection.

    Raises SurveyError naming the field path (``area.features[1].geometry.coordinates[0][2]``) for anything that
    is not a closed ring of at least 4 finite lon/lat positions, and for a polygon that is not simple (a
    self-intersecting ring, a hole outside its shell), saying where.
    """
    polygons: list[Polygon] = []
    _collect(obj, name, polygons)
    if not polygons:
        raise SurveyError(name, "holds no polygon")
    return polygons


def _collect(obj: Any, path: str, out: list[Polygon]) -> None:
    if not isinstance(obj, Mapping):
        raise SurveyError(path, f"is {type(obj).__name__}, not a GeoJSON object")
    kind = obj.get("type")
    if kind == "FeatureCollection":
        features = obj.get("features")
        if not isinstance(features, list):
            raise SurveyError(f"{path}.features", "is missing or not a list")
        for i, feature in enumerate(features):
            _collect(feature, f"{path}.features[{i}]", out)
    elif kind == "Feature":
        if "geometry" not in obj or obj["geometry"] is None:
            raise SurveyError(f"{path}.geometry", "is missing: a Feature of the area needs a Polygon geometry")
        _collect(obj["geometry"], f"{path}.geometry", out)
    elif kind == "Polygon":
        out.append(_polygon(obj.get("coordinates"), f"{path}.coordinates"))
    elif kind == "MultiPolygon":
        coords = obj.get("coordinates")
        if not isinstance(coords, list) or not coords:
            raise SurveyError(f"{path}.coordinates", "is missing or not a non-empty list of polygons")
        for i, rings in enumerate(coords):
            out.append(_polygon(rings, f"{path}.coordinates[{i}]"))
    elif isinstance(kind, str):
        raise SurveyError(f"{path}.type", f"is {kind!r}; an area is a Polygon, MultiPolygon, Feature or "
                          "FeatureCollection")  # fmt: skip
    else:
        raise SurveyError(f"{path}.type", "is missing: not a GeoJSON object")


def _polygon(rings: Any, path: str) -> Polygon:
    if not isinstance(rings, list) or not rings:
        raise SurveyError(path, "is missing or not a non-empty list of rings")
    parsed = [_ring(ring, f"{path}[{i}]") for i, ring in enumerate(rings)]
    polygon = Polygon(parsed[0], parsed[1:])
    if not polygon.is_valid:
        raise SurveyError(path, f"is not a simple polygon: {_validity(polygon)}")
    if polygon.area <= 0.0:
        raise SurveyError(path, "encloses no area")
    return polygon


def _ring(ring: Any, path: str) -> list[tuple[float, float]]:
    if not isinstance(ring, list):
        raise SurveyError(path, "is not a list of [lon, lat] positions")
    points: list[tuple[float, float]] = []
    for i, position in enumerate(ring):
        where = f"{path}[{i}]"
        if not isinstance(position, list) or len(position) < 2:
            raise SurveyError(where, "is not a [lon, lat] position")
        lon, lat = position[0], position[1]
        if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in (lon, lat)):
            raise SurveyError(where, f"{position!r} is not numbers [lon, lat]")
        try:
            check_lat_lon(float(lat), float(lon))
        except ValueError as exc:
            raise SurveyError(where, f"{exc} (GeoJSON orders positions [lon, lat])") from None
        points.append((float(lon), float(lat)))
    if len(points) < 4:
        raise SurveyError(path, f"has {len(points)} positions; a ring needs at least 4 (3 corners and the first again)")
    if points[0] != points[-1]:
        raise SurveyError(path, "is not closed: its last position must repeat the first (GeoJSON rings are closed)")
    return points


def _validity(polygon: Polygon) -> str:
    """shapely's reason, with the place as lat, lon ('Self-intersection at lat 47.66001, lon -122.10302')."""
    text = explain_validity(polygon)
    reason, _, rest = text.partition("[")
    try:
        lon, lat = (float(v) for v in rest.rstrip("]").split()[:2])
    except ValueError:
        return text
    return f"{reason.strip().lower()} at lat {lat:.6f}, lon {lon:.6f}"
