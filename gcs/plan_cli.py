"""``usv-gcs plan survey AREA.geojson --spacing M ... --out FILE``: plan a survey offline (no vehicle, no link).

Reads the area and exclusion GeoJSON files, plans with ``gcs.survey.plan_survey``, writes the mission with the
project's mission-file writer (``gcs.mission_files.save_mission``: .plan or .waypoints by the extension) and
prints the line count, length, time and coverage. Any bad input (a file that is not GeoJSON, a self-intersecting
area, a spacing the area cannot take, a turn radius it cannot hold) is one line ``plan survey: FIELD: reason`` on
stderr, exit 2, and nothing is written.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any, TextIO

# gcs.survey (shapely, numpy) and the mission files (pymavlink) load when a plan is made: --help stays quick
EXIT_OK, EXIT_USAGE = 0, 2
#: the largest GeoJSON file read (a lake outline of 100,000 vertices is ~5 MB)
MAX_GEOJSON_BYTES = 10_000_000


def add_parser(sub: Any) -> None:
    """Add ``plan survey`` to the ``usv-gcs`` sub-commands."""
    plan = sub.add_parser("plan", help="plan a mission offline (no vehicle needed)",
                          description="Plan a mission offline; no vehicle or link is used.")  # fmt: skip
    kinds = plan.add_subparsers(dest="plan_kind", required=True, metavar="KIND")
    survey = kinds.add_parser("survey", help="lawnmower survey of a GeoJSON area",
                              description="Lawnmower survey lines over a GeoJSON Polygon/MultiPolygon area (lon/lat), "
                              "turns planned for the boat's turning radius, every leg and turn inside the area and "
                              "outside its holes and the exclusions.")  # fmt: skip
    survey.add_argument("area", type=Path, metavar="AREA.geojson", help="the area: Polygon, MultiPolygon, Feature or "
                        "FeatureCollection")  # fmt: skip
    survey.add_argument("--spacing", type=float, required=True, metavar="M", help="distance between lines (m)")
    survey.add_argument("--angle", type=float, default=None, metavar="DEG",
                        help="compass bearing of the lines (default: the angle with the fewest turns)")
    survey.add_argument("--turn-radius", type=float, default=0.0, metavar="M",
                        help="the boat's turning radius (m, default 0); use the companion's turn_radius_m")
    survey.add_argument("--clearance", type=float, default=0.0, metavar="M",
                        help="distance every part of the path keeps from the edges and exclusions (m, default 0)")
    survey.add_argument("--exclude", type=Path, action="append", default=[], metavar="OTHER.geojson",
                        help="an area to keep out of (a pier, a moored buoy); repeat for more")
    survey.add_argument("--crosshatch", action="store_true", help="a second pass at right angles to the first")
    survey.add_argument("--speed", type=float, default=None, metavar="M_S",
                        help="survey speed: a DO_CHANGE_SPEED item and the time estimate (default: no speed item, "
                        "time at 2 m/s)")  # fmt: skip
    survey.add_argument("--out", type=Path, required=True, metavar="FILE", help="FILE.plan or FILE.waypoints")


def run(args: argparse.Namespace, out: TextIO, err: TextIO) -> int:
    """Plan and write; the exit status."""
    from gcs.errors import MissionFileError
    from gcs.mission_files import format_for_path, save_mission
    from gcs.survey import SurveyError, SurveySettings, plan_survey

    try:
        if format_for_path(args.out) is None:
            raise SurveyError("--out", f"{args.out}: name a .plan or .waypoints file")
        area = read_geojson(args.area)
        exclusions = [read_geojson(path) for path in args.exclude]
        settings = SurveySettings(spacing_m=args.spacing, angle_deg=args.angle, turn_radius_m=args.turn_radius,
                                  clearance_m=args.clearance, speed_m_s=args.speed,
                                  crosshatch=args.crosshatch)  # fmt: skip
        plan = _named(lambda: plan_survey(area, settings, exclusions), args)
        save_mission(plan.mission_plan(format_for_path(args.out) or plan.mission_plan().format), args.out)
    except (SurveyError, MissionFileError) as exc:
        print(f"plan survey: {exc}", file=err)
        return EXIT_USAGE
    for warning in plan.warnings:
        print(f"plan survey: warning: {warning}", file=err)
    minutes = plan.time_s / 60.0
    out.write(f"{plan.line_count} lines at {plan.angle_deg:.1f} deg, {plan.length_m / 1000:.2f} km, "
              f"{minutes:.1f} min at {plan.speed_m_s:g} m/s, {plan.coverage * 100:.1f} % of "
              f"{plan.area_m2 / 1e4:.2f} ha covered; {len(plan.items)} items written to {args.out}\n")  # fmt: skip
    return EXIT_OK


_CLI_NAMES = {"spacing_m": "--spacing", "angle_deg": "--angle", "turn_radius_m": "--turn-radius",
              "clearance_m": "--clearance", "speed_m_s": "--speed"}  # fmt: skip


def _named(call: Any, args: argparse.Namespace) -> Any:
    """``call()``, with a setting's error naming the command-line flag and a file's error naming the file."""
    from gcs.survey import SurveyError

    try:
        return call()
    except SurveyError as exc:
        head, _, rest = exc.field.partition(".")
        head, _, index = head.partition("[")
        if exc.field in _CLI_NAMES:
            raise SurveyError(f"{_CLI_NAMES[exc.field]} ({exc.field})", exc.reason) from None
        if head == "area":
            raise SurveyError(f"{args.area}: {exc.field}", exc.reason) from None
        if head == "exclusions" and index:
            path = args.exclude[int(index.rstrip("]"))]
            raise SurveyError(f"{path}: {exc.field}", exc.reason) from None
        raise


def read_geojson(path: Path) -> Any:
    """The JSON of a GeoJSON file; SurveyError naming the file (and line) when it cannot be read as JSON."""
    from gcs.survey import SurveyError

    try:
        size = path.stat().st_size
        if size > MAX_GEOJSON_BYTES:
            raise SurveyError(str(path), f"is {size / 1e6:.1f} MB, over the {MAX_GEOJSON_BYTES / 1e6:.0f} MB "
                              "limit; not read")  # fmt: skip
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise SurveyError(str(path), "file not found") from None
    except IsADirectoryError:
        raise SurveyError(str(path), "is a directory, not a GeoJSON file") from None
    except UnicodeDecodeError as exc:
        raise SurveyError(str(path), f"not UTF-8 text (byte {exc.start})") from None
    except OSError as exc:
        raise SurveyError(str(path), f"cannot read: {exc.strerror or exc}") from None
    try:
        return json.loads(text, parse_constant=_no_constant)
    except json.JSONDecodeError as exc:
        raise SurveyError(f"{path}:{exc.lineno}", f"not JSON: {exc.msg} (column {exc.colno})") from None
    except ValueError as exc:
        raise SurveyError(str(path), str(exc)) from None


def _no_constant(name: str) -> float:
    raise ValueError(f"{name} is not a JSON number (GeoJSON positions are finite numbers)")

