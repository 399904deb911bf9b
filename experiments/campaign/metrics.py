"""Scores of one run from its true trajectory, the same for every controller and fidelity (pure numpy).

The cross-track error (XTE) of a sample is its distance to the mission's polyline (home, then every waypoint):
the nearest leg, whichever leg the controller thought it was on. A sample within ``corner_radius_m`` of an inner
waypoint is "at a corner", any other "on a straight leg"; each group gets RMS, max and 95th percentile.
Settling, per leg after a corner: the time from leaving the corner zone until the XTE is inside ``settle_band_m``
for the rest of that leg's straight part (0 if it never left the band, inf if it never settled).
Rudder activity: the RMS rudder angle and the rudder travel per second (sum |d delta| / duration, which does not
depend on how often the rudder was sampled). ``start_offset_m``: how far from home (the path's start) the first
sample is.
"""

from __future__ import annotations

import math

import numpy as np

METRIC_COLUMNS = (
    "completed", "sim_time_s", "xte_rms_straight_m", "xte_max_straight_m", "xte_p95_straight_m",
    "xte_rms_corner_m", "xte_max_corner_m", "xte_p95_corner_m", "settling_mean_s", "settling_max_s",
    "rudder_rms_deg", "rudder_travel_deg_s", "samples", "start_offset_m",
)  # fmt: skip


def polyline_distances(points: np.ndarray, waypoints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance of every point (K, 2) to the polyline through ``waypoints`` (M, 2), and the nearest leg's index."""
    a, b = waypoints[:-1], waypoints[1:]
    ab = b - a  # (L, 2)
    # element-wise products only (no einsum or BLAS, whose rounding may depend on memory alignment or threads):
    # the same trajectory gives bit-identical metrics in any process
    length2 = np.maximum(ab[:, 0] * ab[:, 0] + ab[:, 1] * ab[:, 1], 1e-12)
    dn = points[:, None, 0] - a[None, :, 0]  # (K, L)
    de = points[:, None, 1] - a[None, :, 1]
    s = np.clip((dn * ab[None, :, 0] + de * ab[None, :, 1]) / length2, 0.0, 1.0)
    rn, re = dn - s * ab[None, :, 0], de - s * ab[None, :, 1]
    dist = np.sqrt(rn * rn + re * re)  # (K, L)
    leg = np.argmin(dist, axis=1)
    return dist[np.arange(len(points)), leg], leg


def _stats(values: np.ndarray) -> tuple[float, float, float]:
    if values.size == 0:
        return math.nan, math.nan, math.nan
    return float(np.sqrt(np.mean(values**2))), float(values.max()), float(np.percentile(values, 95.0))


def _settling(t: np.ndarray, xte: np.ndarray, leg: np.ndarray, corner: np.ndarray, band_m: float,
              n_legs: int) -> list[float]:  # fmt: skip
    times = []
    for j in range(1, n_legs):
        on_leg = np.flatnonzero((leg == j) & ~corner)
        if on_leg.size == 0:
            continue
        outside = np.flatnonzero(np.abs(xte[on_leg]) > band_m)
        if outside.size == 0:
            times.append(0.0)
        elif outside[-1] == on_leg.size - 1:
            times.append(math.inf)
        else:
            times.append(float(t[on_leg[outside[-1] + 1]] - t[on_leg[0]]))
    return times


def score(
    time_s: np.ndarray,
    north_east: np.ndarray,
    rudder_rad: np.ndarray,
    waypoints: np.ndarray,
    *,
    completed: bool,
    corner_radius_m: float,
    settle_band_m: float,
) -> dict[str, float | bool | int]:
    """The metric columns (``METRIC_COLUMNS``) of one run; see the module docstring."""
    if len(time_s) < 2:
        raise ValueError(f"a run needs at least 2 samples to score, got {len(time_s)}")
    xte, leg = polyline_distances(north_east, waypoints)
    inner = waypoints[1:-1]
    if inner.size:
        dn = north_east[:, None, 0] - inner[None, :, 0]
        de = north_east[:, None, 1] - inner[None, :, 1]
        near = np.sqrt(dn * dn + de * de).min(axis=1)
        corner = near <= corner_radius_m
    else:
        corner = np.zeros(len(xte), dtype=bool)
    straight_stats = _stats(xte[~corner])
    corner_stats = _stats(xte[corner])
    settle = _settling(time_s, xte, leg, corner, settle_band_m, len(waypoints) - 1)
    duration = float(time_s[-1] - time_s[0])
    travel = float(np.degrees(np.sum(np.abs(np.diff(rudder_rad))))) / duration
    return {
        "completed": bool(completed),
        "sim_time_s": duration,
        "xte_rms_straight_m": straight_stats[0],
        "xte_max_straight_m": straight_stats[1],
        "xte_p95_straight_m": straight_stats[2],
        "xte_rms_corner_m": corner_stats[0],
        "xte_max_corner_m": corner_stats[1],
        "xte_p95_corner_m": corner_stats[2],
        "settling_mean_s": float(np.mean(settle)) if settle else math.nan,
        "settling_max_s": float(np.max(settle)) if settle else math.nan,
        "rudder_rms_deg": float(np.degrees(np.sqrt(np.mean(rudder_rad**2)))),
        "rudder_travel_deg_s": travel,
        "samples": len(time_s),
        "start_offset_m": float(math.hypot(*north_east[0])),
    }
