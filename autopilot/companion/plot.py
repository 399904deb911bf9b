"""``python -m autopilot plot LOG... --out FILE.png``: one engagement, or a whole trip (several engagement logs, or
the directory holding them) in one figure set (``usvcore.trip_plot``, which the shore app draws a trip's with too).
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

from autopilot.companion.log import read_log
from usvcore.trip_plot import Engagement, Trip, draw_trip, trip_of, trip_png

LOG_GLOB = "engagement-*.csv"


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


def load_trip(paths: Iterable[str | Path]) -> Trip:
    """Read the logs (``log_files``) into one trip, in time order; logs without a step are left out. ValueError
    naming the file for one that is not a companion log, and when no log has a step."""
    paths = list(paths)
    logs = []
    for path in log_files(paths):
        columns, meta = read_log(path)
        logs.append((str(path), columns, meta))
    return trip_of(logs, ", ".join(str(p) for p in paths))


def plot_trip(logs: Iterable[str | Path], out: str | Path) -> Path:
    """Draw the logs (files, or directories of them) as one trip into ``out``; ValueError for a file that is not a
    companion log, a missing one, or nothing to draw."""
    png = trip_png(load_trip(list(logs)))
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_bytes(png)
    return out


def plot_log(log: str | Path, out: str | Path) -> Path:
    """One engagement log (with its JSON sidecar, if any, for the path) drawn into ``out``."""
    return plot_trip([log], out)


__all__ = ["Engagement", "LOG_GLOB", "Trip", "draw_trip", "load_trip", "log_files", "plot_log", "plot_trip"]
