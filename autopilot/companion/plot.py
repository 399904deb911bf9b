"""``python -m autopilot plot LOG... --out FILE.png``: one engagement, or a whole trip (several engagement logs, or
the directory holding them), drawn in four panels: the track on the mission's path (North-East), the cross-track
error, the command (rudder or yaw rate), and the disturbance and drift estimates, against the time since the
trip's first step: the flight controller's (a simulator's sped-up time too), or the companion's wall clock when the
flight controller's went back between engagements (it rebooted). Logs are put in order by the wall clock. Each
engagement is a line of its own, never joined to the next; the time between engagements is shaded ("not
engaged"). Logs with a frame in their sidecar are drawn in the first one's frame.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from autopilot.companion.log import read_log
from usvcore.engagement_log import Columns, frame_of
from usvcore.geo import LocalFrame

if TYPE_CHECKING:
    from matplotlib.figure import Figure

LOG_GLOB = "engagement-*.csv"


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


def log_files(paths: Iterable[str | Path]) -> list[Path]:
    """The engagement logs named: files as given, a directory as the ``engagement-*.csv`` in it. ValueError for a
    path that does not exist, or a directory without a log."""
    out: list[Path] = []
    for given in paths:
        path = Path(given)
        if path.is_dir():
            found = sorted(path.glob(LOG_GLOB))
            if not found:
                raise ValueError(f"{path}: no {LOG_GLOB} in this directory")
            out += found
        elif path.exists():
            out.append(path)
        else:
            raise ValueError(f"cannot read log {str(path)!r}: no such file or directory")
    if not out:
        raise ValueError("no log given")
    return out


def _frame(meta: dict[str, Any], source: Path) -> LocalFrame | None:
    frame = frame_of(meta, str(source.with_suffix(".json")))
    return None if frame is None else LocalFrame(*frame)


def load_trip(paths: Iterable[str | Path]) -> Trip:
    """Read the logs (``log_files``) into one trip, in time order; logs without a step are left out. ValueError
    naming the file for one that is not a companion log, and when no log has a step."""
    paths = list(paths)
    logs = []
    for path in log_files(paths):
        columns, meta = read_log(path)
        if columns["wall_time_s"]:
            logs.append((float(columns["wall_time_s"][0]), path, columns, meta, _frame(meta, path)))
    if not logs:
        raise ValueError(f"{', '.join(str(p) for p in paths)}: the log has no control step")
    logs.sort(key=lambda log: log[0])
    fc = [(float(log[2]["fc_time_s"][0]), float(log[2]["fc_time_s"][-1])) for log in logs]
    clock = "fc_time_s" if all(b[0] >= a[1] for a, b in zip(fc, fc[1:], strict=False)) else "wall_time_s"
    start = float(logs[0][2][clock][0])
    common = next((log[4] for log in logs if log[4] is not None), None)
    engagements = []
    for _, path, columns, meta, own in logs:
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
        engagements.append(Engagement(path.name, meta, columns, [float(v) - start for v in columns[clock]],
                                      north, east, route))  # fmt: skip
    return Trip(engagements, start, clock)


def draw_trip(trip: Trip) -> Figure:
    """The trip's figure (matplotlib, off-screen)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(12, 8))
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


def plot_trip(logs: Iterable[str | Path], out: str | Path) -> Path:
    """Draw the logs (files, or directories of them) as one trip into ``out``; ValueError for a file that is not a
    companion log, a missing one, or nothing to draw."""
    trip = load_trip(list(logs))
    fig = draw_trip(trip)
    import matplotlib.pyplot as plt

    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out


def plot_log(log: str | Path, out: str | Path) -> Path:
    """One engagement log (with its JSON sidecar, if any, for the path) drawn into ``out``."""
    return plot_trip([log], out)


__all__ = ["Engagement", "LOG_GLOB", "Trip", "draw_trip", "load_trip", "log_files", "plot_log", "plot_trip"]
