"""``python -m autopilot plot LOG --out FILE.png``: one engagement drawn in four panels: the track on the mission's
path (North-East), the cross-track error, the command (rudder or yaw rate), and the disturbance and drift estimates,
against the flight controller's time."""

from __future__ import annotations

from pathlib import Path

from autopilot.companion.log import read_log


def plot_log(log: str | Path, out: str | Path) -> Path:
    """Draw ``log`` (with its JSON sidecar, if any, for the path) into ``out``; ValueError for a file that is not
    a companion log."""
    columns, meta = read_log(log)
    if not columns["fc_time_s"]:
        raise ValueError(f"{log}: the log has no control step")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t0 = float(columns["fc_time_s"][0])
    t = [float(v) - t0 for v in columns["fc_time_s"]]
    fig, axes = plt.subplots(2, 2, figsize=(12, 8))
    track, xte, command, estimates = axes[0][0], axes[0][1], axes[1][0], axes[1][1]
    path = meta.get("path") or []
    if path:
        track.plot([p[1] for p in path], [p[0] for p in path], "k--o", markersize=3, label="mission path")
    track.plot(columns["east_m"], columns["north_m"], "b-", linewidth=1, label="track")
    track.set_xlabel("east (m)")
    track.set_ylabel("north (m)")
    track.set_aspect("equal", adjustable="datalim")
    track.legend(loc="best")
    track.set_title(f"{meta.get('backend', '?')} back-end, {meta.get('controller', '?')} controller")
    xte.plot(t, columns["cross_track_m"], "b-", linewidth=1)
    xte.axhline(0.0, color="k", linewidth=0.5)
    xte.set_ylabel("cross-track error (m, + = right)")
    xte.set_xlabel("time (s)")
    command.plot(t, columns["command"], "r-", linewidth=1)
    command.set_ylabel(meta.get("command_unit", "command"))
    command.set_xlabel("time (s)")
    estimates.plot(t, columns["disturbance"], "g-", linewidth=1, label="yaw disturbance")
    estimates.plot(t, columns["drift_m_s"], "m-", linewidth=1, label="lateral drift (m/s)")
    estimates.set_xlabel("time (s)")
    estimates.legend(loc="best")
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out
