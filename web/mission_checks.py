"""Sanity checks on a mission before it goes to a boat: how far its first waypoint is from the boat, its longest leg,
its total length and the leg speeds it sets, each against a limit from the settings, and whether it stays inside its
own geofence (``fence_problem``: every waypoint and every leg, not only the vertices, ``fence_margin_m`` from the
line). A check that fails is a problem naming the value, the limit and the setting (or the waypoint and the fence
shape); the upload is refused and nothing is sent.

Pure functions on the mission items (as ``web.missions.to_items`` makes them: item 0 home, then NAV_WAYPOINTs and
DO_CHANGE_SPEEDs) and the boat's position; distances from ``usvcore.geo.distance_m`` (any range).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from usvcore.fence import Fence, FenceGeometry, check_mission
from usvcore.geo import distance_m
from usvcore.mission import MissionItem


@dataclass(frozen=True)
class Limits:
    max_distance_from_vehicle_m: float
    max_leg_m: float
    max_total_length_m: float
    min_speed_m_s: float
    max_speed_m_s: float


@dataclass(frozen=True)
class Figures:
    """What the checks measured; waypoints are numbered from 1 as the editor's table counts them."""

    waypoints: int
    distance_from_vehicle_m: float | None  # boat to waypoint 1; None when the boat's position is not known
    longest_leg_m: float
    longest_leg_to: int  # the waypoint that leg ends at (0: no leg)
    total_length_m: float
    speeds_m_s: tuple[tuple[int, float], ...]  # (waypoint the speed applies from, m/s) for each speed set

    def to_dict(self) -> dict[str, object]:
        return {"waypoints": self.waypoints, "distance_from_vehicle_m": self.distance_from_vehicle_m,
                "longest_leg_m": self.longest_leg_m, "longest_leg_to": self.longest_leg_to,
                "total_length_m": self.total_length_m,
                "speeds_m_s": [speed for _wp, speed in self.speeds_m_s]}  # fmt: skip


def length_text(metres: float) -> str:
    """A distance as the crew reads it: "850 m", "4,321 m", "6,012.3 km"."""
    return f"{metres:,.0f} m" if metres < 10_000.0 else f"{metres / 1000.0:,.1f} km"


def measure(items: Sequence[MissionItem], vehicle: tuple[float, float] | None) -> Figures:
    """The figures of a mission (home item 0 not flown, so not a leg) from a boat at ``vehicle`` (lat, lon)."""
    points: list[tuple[float, float]] = []
    speeds: list[tuple[int, float]] = []
    for item in items[1:]:
        if item.command == mavlink.MAV_CMD_NAV_WAYPOINT and item.is_global:
            points.append((item.x, item.y))
        elif item.command == mavlink.MAV_CMD_DO_CHANGE_SPEED and item.param2 > 0:
            speeds.append((len(points) + 1, item.param2))
    legs = [distance_m(*a, *b) for a, b in zip(points, points[1:], strict=False)]
    longest = max(range(len(legs)), key=legs.__getitem__, default=None)
    away = None if vehicle is None or not points else distance_m(*vehicle, *points[0])
    return Figures(len(points), away, 0.0 if longest is None else legs[longest],
                   0 if longest is None else longest + 2, sum(legs), tuple(speeds))  # fmt: skip


def problems(figures: Figures, limits: Limits) -> list[str]:
    """Each figure over its limit, naming the value, the limit and the setting that sets it (empty: all fine)."""
    found = []
    away = figures.distance_from_vehicle_m
    if away is not None and away > limits.max_distance_from_vehicle_m:
        found.append(f"distance from the boat: waypoint 1 is {length_text(away)} from the boat (limit "
                     f"{length_text(limits.max_distance_from_vehicle_m)}, max_distance_from_vehicle_m)")  # fmt: skip
    if figures.longest_leg_m > limits.max_leg_m:
        leg = length_text(figures.longest_leg_m)
        found.append(f"longest leg: the leg to waypoint {figures.longest_leg_to} is {leg} (limit "
                     f"{length_text(limits.max_leg_m)}, max_leg_m)")  # fmt: skip
    if figures.total_length_m > limits.max_total_length_m:
        found.append(f"total length: {length_text(figures.total_length_m)} (limit "
                     f"{length_text(limits.max_total_length_m)}, max_total_length_m)")  # fmt: skip
    for waypoint, speed in figures.speeds_m_s:
        if not limits.min_speed_m_s <= speed <= limits.max_speed_m_s:
            found.append(f"speed: {speed:g} m/s on the leg to waypoint {waypoint} is outside "
                         f"{limits.min_speed_m_s:g}..{limits.max_speed_m_s:g} m/s (min_speed_m_s, max_speed_m_s)")
    return found


def fence_problem(items: Sequence[MissionItem], fence: Fence, margin_m: float) -> str | None:
    """The first waypoint (or its leg) that leaves ``fence`` or comes within ``margin_m`` of its line, named as the
    editor counts waypoints and as the vehicle numbers items; None when the mission stays inside (or has no fence)."""
    problem = check_mission(items, FenceGeometry(fence), margin_m)
    if problem is None:
        return None
    waypoint = sum(1 for i in items[1 : problem.seq + 1] if i.command == mavlink.MAV_CMD_NAV_WAYPOINT and i.is_global)
    who = "home" if problem.seq == 0 else f"waypoint {waypoint} (item {problem.seq})"
    margin = f" or comes within {margin_m:g} m of it (fence_margin_m)" if margin_m > 0 else ""
    if problem.leg_from is None:
        return f"fence: {who} is outside the mission's fence{margin}: {problem.shape}"
    return f"fence: the leg to {who} leaves the mission's fence{margin}: {problem.shape}"


__all__ = ["Figures", "Limits", "fence_problem", "length_text", "measure", "problems"]
