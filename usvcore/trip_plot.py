"""A whole trip's engagement logs drawn as one figure set (the companion's ``plot``, and the shore app's trip plot):
four panels, the track on the mission's path (North-East), the cross-track error, the command (rudder or yaw rate),
and the disturbance and drift estimates, against the time since the trip's first step: the flight controller's (a
simulator's sped-up time too), or the companion's wall clock when the flight controller's went back between
engagements (it rebooted). Logs are put in order by the wall clock. Each engagement is a line of its own, never
joined to the next; the time between engagements is shaded ("not engaged"). Logs with a frame in their sidecar are
drawn in the first one's frame.

Pure but for matplotlib (imported when drawing): the logs come parsed (``usvcore.engagement_log``), whoever read them
(the companion's files, the shore app's store).
"""

from __future__ import annotations

import io
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import PurePath
from typing import TYPE_CHECKING, Any

from usvcore.engagement_log import Columns, frame_of
from usvcore.geo import LocalFrame

if TYPE_CHECKING:
    from matplotlib.figure import Figure


@dataclass(frozen=True)
class Engagement:
    """One engagement log, its times relative to the trip's start and its track and path in the trip's frame."""

    name: str
    meta: dict[str, Any]
    columns: Columns
    t: list[float]  # s since the trip's first step
    north_m: list[float]
    east_m: list[float]
    path: list[tuple[float, float]]


@dataclass(frozen=True)
class Trip:
    engagements: list[Engagement]  # in time order
    start_s: float  # the first step's time on the trip's clock
    clock: str  # the column the times come from: "fc_time_s", or "wall_time_s" after a flight controller's reboot

    @property
    def gaps(self) -> list[tuple[float, float]]:
        """(end of one engagement, start of the next), s since the trip's start."""
        return [(a.t[-1], b.t[0]) for a, b in zip(self.engagements, self.engagements[1:], strict=False)]


def _frame(meta: dict[str, Any], csv_source: PurePath) -> LocalFrame | None:
    frame = frame_of(meta, str(csv_source.with_suffix(".json")))
    return None if frame is None else LocalFrame(*frame)


def trip_of(logs: Iterable[tuple[str, Columns, dict[str, Any]]], what: str = "the logs") -> Trip:
    """One trip of the logs (the CSV's path or name, its columns, its sidecar's metadata: as ``usvcore
    .engagement_log`` parses them), in time order; logs without a step are left out. ValueError naming ``what``
    when no log has a step, or naming the sidecar whose frame is not one."""
    steps = []
    for source, columns, meta in logs:
        path = PurePath(source)
        if columns["wall_time_s"]:
            steps.append((float(columns["wall_time_s"][0]), path.name, columns, meta, _frame(meta, path)))
    if not steps:
        raise ValueError(f"{what}: the log has no control step")
    steps.sort(key=lambda log: log[0])
    fc = [(float(log[2]["fc_time_s"][0]), float(log[2]["fc_time_s"][-1])) for log in steps]
    clock = "fc_time_s" if all(b[0] >= a[1] for a, b in zip(fc, fc[1:], strict=False)) else "wall_time_s"
    start = float(steps[0][2][clock][0])
    common = next((log[4] for log in steps if log[4] is not None), None)
    engagements = []
    for _, name, columns, meta, own in steps:
        north = [float(v) for v in columns["north_m"]]
        east = [float(v) for v in columns["east_m"]]
        route = [(float(p[0]), float(p[1])) for p in meta.get("path") or []]
        if own is not None and common is not None and own != common:  # another frame: into the first one's

            def move(n: float, e: float, own: LocalFrame = own) -> tuple[float, float]:
                assert common is not None
                return common.to_ne(*own.to_wgs84(n, e))

            moved = [move(n, e) for n, e in zip(north, east, strict=True)]
            north, east = [p[0] for p in moved], [p[1] for p in moved]
            route = [move(n, e) for n, e in route]
        engagements.append(Engagement(name, meta, columns, [float(v) - start for v in columns[clock]],
                                      north, east, route))  # fmt: skip
    return Trip(engagements, start, clock)


def draw_trip(trip: Trip) -> Figure:
    """The trip's figure (matplotlib's Figure without pyplot: off-screen, nothing global, safe in a server's
    threads)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(12, 8))
    axes = fig.subplots(2, 2)
    track, xte, command, estimates = axes[0][0], axes[0][1], axes[1][0], axes[1][1]
    drawn_paths: list[list[tuple[float, float]]] = []
    for k, e in enumerate(trip.engagements):
        first = k == 0
        if e.path and e.path not in drawn_paths:  # the same mission re-engaged: its path once
            drawn_paths.append(e.path)
            track.plot([p[1] for p in e.path], [p[0] for p in e.path], "k--o", markersize=3,
                       label="mission path" if len(drawn_paths) == 1 else None)  # fmt: skip
        track.plot(e.east_m, e.north_m, "b-", linewidth=1, label="track" if first else None)
        xte.plot(e.t, e.columns["cross_track_m"], "b-", linewidth=1)
        command.plot(e.t, e.columns["command"], "r-", linewidth=1)
        estimates.plot(e.t, e.columns["disturbance"], "g-", linewidth=1, label="yaw disturbance" if first else None)
        estimates.plot(e.t, e.columns["drift_m_s"], "m-", linewidth=1, label="lateral drift (m/s)" if first else None)
    for k, (a, b) in enumerate(trip.gaps):
        for ax in (xte, command, estimates):
            ax.axvspan(a, b, color="0.85", zorder=0, label="not engaged" if k == 0 and ax is xte else None)
    track.set_xlabel("east (m)")
    track.set_ylabel("north (m)")
    track.set_aspect("equal", adjustable="datalim")
    track.legend(loc="best")
    backends = sorted({str(e.meta.get("backend", "?")) for e in trip.engagements})
    controllers = sorted({str(e.meta.get("controller", "?")) for e in trip.engagements})
    n = len(trip.engagements)
    track.set_title(f"{'/'.join(backends)} back-end, {'/'.join(controllers)} controller"
                    + (f", {n} engagements" if n > 1 else ""))  # fmt: skip
    xte.axhline(0.0, color="k", linewidth=0.5)
    xte.set_ylabel("cross-track error (m, + = right)")
    if trip.gaps:
        xte.legend(loc="best")
    units = sorted({str(e.meta.get("command_unit", "command")) for e in trip.engagements})
    command.set_ylabel(" / ".join(units))
    which = "flight controller's" if trip.clock == "fc_time_s" else "companion's wall clock"
    for ax in (xte, command, estimates):
        ax.set_xlabel(f"time since the first engagement (s, {which})" if n > 1 else f"time (s, {which})")
    estimates.legend(loc="best")
    fig.tight_layout()
    return fig


def trip_png(trip: Trip, dpi: int = 100) -> bytes:
    """The trip's figure as PNG bytes."""
    buffer = io.BytesIO()
    draw_trip(trip).savefig(buffer, format="png", dpi=dpi)
    return buffer.getvalue()


__all__ = ["Engagement", "Trip", "draw_trip", "trip_of", "trip_png"]
