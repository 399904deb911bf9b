"""The paper's Fig. 6 study: four controllers side by side on the nonlinear kinematics, figure and metrics tables.

Controllers: the paper's MPC with its disturbance observer, the same MPC without the observer, the LOS + PID
baseline, and the project's recommended configuration. Scenarios: Fig. 6 (literal K, sinusoidal yaw disturbance,
perfect measurements as in the paper), the same with noisy sensors, and, beyond the paper, a steady 0.2 m/s cross
current and a constant yaw disturbance.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from autopilot.closed_loop import (
    LosPidPilot,
    Metrics,
    MpcPilot,
    Pilot,
    Scenario,
    SensorNoise,
    SimulationResult,
    YawDisturbance,
    compute_metrics,
    simulate,
)
from autopilot.config import HEU3_PAPER
from autopilot.controller_config import LOS_PID_BASELINE, PAPER, RECOMMENDED
from autopilot.nomoto import NomotoModel

#: metrics "after" this time, and the band the cross-track error must settle in
AFTER_S = 60.0
BAND_M = 0.5
#: beyond-the-paper scenarios
CROSS_CURRENT_M_S = 0.2
CONSTANT_YAW_DISTURBANCE = 1.0
#: sensor noise of the noisy Fig. 6 variant: a MEMS gyro, a GNSS compass, RTK-class position
NOISE = SensorNoise(yaw_rate_std_rad_s=math.radians(0.5), heading_std_rad=math.radians(0.5), cross_track_std_m=0.05)


@dataclass(frozen=True)
class ControllerEntry:
    name: str
    make: Callable[[NomotoModel], Pilot]


def controllers() -> list[ControllerEntry]:
    """The four controllers compared, built for the model the controller believes in."""
    return [
        ControllerEntry("MPC + observer (paper)", lambda m: MpcPilot(m, PAPER, "MPC + observer (paper)")),
        ControllerEntry("MPC, no observer", lambda m: MpcPilot(m, PAPER.with_(use_observer=False), "MPC, no observer")),
        ControllerEntry("LOS + PID", lambda m: LosPidPilot(m, LOS_PID_BASELINE)),
        ControllerEntry("recommended", lambda m: MpcPilot(m, RECOMMENDED, "recommended")),
    ]


def fig6_scenario(duration_s: float = 120.0, plant: NomotoModel = HEU3_PAPER) -> Scenario:
    """Fig. 6: literal K, T, U, 0.08 s, start (0, -45/57.3, 15), d = 2 sin(2 pi 0.1 t)."""
    return Scenario(plant=plant, duration_s=duration_s)


def noisy_fig6_scenario(duration_s: float = 120.0, plant: NomotoModel = HEU3_PAPER) -> Scenario:
    """Fig. 6 with the controller measuring through noisy sensors (``NOISE``, seeded)."""
    return Scenario(plant=plant, duration_s=duration_s, noise=NOISE)


def cross_current_scenario(duration_s: float = 120.0, plant: NomotoModel = HEU3_PAPER) -> Scenario:
    """Fig. 6's start, no yaw disturbance, a steady current pushing the boat across the path."""
    return Scenario(
        plant=plant, duration_s=duration_s, disturbance=YawDisturbance(), cross_current_m_s=CROSS_CURRENT_M_S
    )


def constant_yaw_scenario(duration_s: float = 120.0, plant: NomotoModel = HEU3_PAPER) -> Scenario:
    """Fig. 6's start with a constant yaw disturbance (e.g. a steady wind moment)."""
    return Scenario(plant=plant, duration_s=duration_s, disturbance=YawDisturbance(bias=CONSTANT_YAW_DISTURBANCE))


@dataclass(frozen=True)
class StudyRow:
    """One controller's results."""

    controller: str
    fig6: Metrics
    noisy_fig6: Metrics
    cross_current_steady_m: float
    constant_yaw_steady_m: float


@dataclass(frozen=True)
class PaperStudy:
    rows: list[StudyRow]
    runs: dict[str, SimulationResult]  # Fig. 6 runs by controller name
    duration_s: float


def run_study(duration_s: float = 120.0) -> PaperStudy:
    """Run every controller on the three scenarios (the controllers use the plant's own model)."""
    rows, runs = [], {}
    for entry in controllers():
        fig6 = simulate(fig6_scenario(duration_s), entry.make(HEU3_PAPER))
        noisy = simulate(noisy_fig6_scenario(duration_s), entry.make(HEU3_PAPER))
        current = simulate(cross_current_scenario(duration_s), entry.make(HEU3_PAPER))
        constant = simulate(constant_yaw_scenario(duration_s), entry.make(HEU3_PAPER))
        runs[entry.name] = fig6
        rows.append(
            StudyRow(
                controller=entry.name,
                fig6=compute_metrics(fig6, BAND_M, AFTER_S),
                noisy_fig6=compute_metrics(noisy, BAND_M, AFTER_S),
                cross_current_steady_m=compute_metrics(current, BAND_M, AFTER_S).steady_error_m,
                constant_yaw_steady_m=compute_metrics(constant, BAND_M, AFTER_S).steady_error_m,
            )
        )
    return PaperStudy(rows=rows, runs=runs, duration_s=duration_s)


@dataclass(frozen=True)
class Column:
    """One column of the metrics tables: JSON/CSV key, markdown title, number format (None: text), its value."""

    key: str
    title: str
    fmt: str | None
    value: Callable[[StudyRow], float | str]


#: one list for the markdown, JSON and CSV tables
_COLUMNS = [
    Column("controller", "controller", None, lambda r: r.controller),
    Column("settling_s", "settles in 0.5 m at (s)", "{:.1f}", lambda r: r.fig6.settling_time_s),
    Column("first_entry_s", "first within 0.5 m (s)", "{:.1f}", lambda r: r.fig6.first_entry_s),
    Column("overshoot_m", "overshoot (m)", "{:.2f}", lambda r: r.fig6.overshoot_m),
    Column("rms_after_settling_m", "RMS after settling (m)", "{:.3f}", lambda r: r.fig6.rms_after_settling_m),
    Column("max_after_settling_m", "max after settling (m)", "{:.3f}", lambda r: r.fig6.max_after_settling_m),
    Column("rms_after_60s_m", "RMS after 60 s (m)", "{:.3f}", lambda r: r.fig6.rms_after_m),
    Column("max_after_60s_m", "max after 60 s (m)", "{:.3f}", lambda r: r.fig6.max_after_m),
    Column("rudder_rate_rms_deg_s", "rudder rate RMS (deg/s)", "{:.2f}", lambda r: r.fig6.rudder_rate_rms_deg_s),
    Column("rudder_travel_deg_per_s", "rudder travel (deg/s)", "{:.2f}", lambda r: r.fig6.rudder_travel_deg_per_s),
    Column("noisy_rms_after_60s_m", "noisy sensors: RMS after 60 s (m)", "{:.3f}", lambda r: r.noisy_fig6.rms_after_m),
    Column(
        "noisy_rudder_rate_rms_deg_s",
        "noisy sensors: rudder rate RMS (deg/s)",
        "{:.1f}",
        lambda r: r.noisy_fig6.rudder_rate_rms_deg_s,
    ),
    Column("cross_current_steady_m", "steady e, 0.2 m/s current (m)", "{:.3f}", lambda r: r.cross_current_steady_m),
    Column("constant_yaw_steady_m", "steady e, constant yaw dist. (m)", "{:.3f}", lambda r: r.constant_yaw_steady_m),
]


def table_records(study: PaperStudy) -> list[dict[str, float | str]]:
    """One flat record per controller (the JSON/CSV rows); inf means "never", nan "not applicable"."""
    return [{c.key: c.value(row) for c in _COLUMNS} for row in study.rows]


def _cell(value: float | str, fmt: str | None) -> str:
    if fmt is None:
        return str(value)
    if isinstance(value, float) and math.isinf(value):
        return "never"
    if isinstance(value, float) and math.isnan(value):
        return "-"
    return fmt.format(value)


def markdown_table(study: PaperStudy) -> str:
    """The metrics as a markdown table (Fig. 6 scenario, plus the two steady-error scenarios)."""
    header = "| " + " | ".join(c.title for c in _COLUMNS) + " |"
    rule = "| " + " | ".join("---" for _ in _COLUMNS) + " |"
    lines = [header, rule]
    for record in table_records(study):
        lines.append("| " + " | ".join(_cell(record[c.key], c.fmt) for c in _COLUMNS) + " |")
    return "\n".join(lines) + "\n"


def _json_value(value: object) -> object:
    if isinstance(value, float) and not math.isfinite(value):
        return None if math.isnan(value) else "inf"
    return value


def write_outputs(study: PaperStudy, out_dir: Path, figure: bool = True) -> list[Path]:
    """Write metrics.md, metrics.json, metrics.csv and (optionally) fig6.png into ``out_dir``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    records = table_records(study)
    paths = [out_dir / "metrics.md", out_dir / "metrics.json", out_dir / "metrics.csv"]
    paths[0].write_text(markdown_table(study))
    scenario = asdict(fig6_scenario(study.duration_s))
    meta = {
        "scenario": {k: (list(v) if isinstance(v, tuple) else v) for k, v in scenario.items()},
        "band_m": BAND_M,
        "after_s": AFTER_S,
        "cross_current_m_s": CROSS_CURRENT_M_S,
        "constant_yaw_disturbance": CONSTANT_YAW_DISTURBANCE,
        "noise": asdict(NOISE),
    }
    paths[1].write_text(
        json.dumps({"meta": meta, "rows": [{k: _json_value(v) for k, v in r.items()} for r in records]}, indent=2)
    )
    with paths[2].open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=[c.key for c in _COLUMNS])
        writer.writeheader()
        writer.writerows(records)
    if figure:
        paths.append(out_dir / "fig6.png")
        plot_study(study, paths[-1])
    return paths


def plot_study(study: PaperStudy, path: Path) -> None:
    """Six panels as in Fig. 6 plus rudder and disturbance estimate: e, psi_bar, r, trajectory, rudder, d vs d_hat."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 2, figsize=(13, 11), constrained_layout=True)
    ax_e, ax_psi, ax_r, ax_traj, ax_rud, ax_d = axes.ravel()
    for i, (name, run) in enumerate(study.runs.items()):
        t, style = run.time_s, {"label": name, "lw": 1.0, "color": f"C{i}"}
        ax_e.plot(t, run.cross_track_m, **style)
        ax_psi.plot(t, np.degrees(run.states[:, 1]), **style)
        ax_r.plot(t, np.degrees(run.states[:, 0]), **style)
        ax_traj.plot(run.along_track_m, run.cross_track_m, **style)
        ax_rud.plot(t[:-1], np.degrees(run.rudder_rad), **style)
        if np.any(run.disturbance_estimate):
            ax_d.plot(t[:-1], run.disturbance_estimate, **{**style, "label": f"d_hat, {name}"})
    first = next(iter(study.runs.values()))
    ax_d.plot(first.time_s[:-1], first.disturbance_true, "k--", label="true d", lw=1.0)
    ax_e.axhspan(-BAND_M, BAND_M, color="0.85", zorder=0)
    panels = [
        (ax_e, "(a) cross-track error e (m)", "t (s)"),
        (ax_psi, "(b) heading error psi_bar (deg)", "t (s)"),
        (ax_r, "(c) yaw rate r (deg/s)", "t (s)"),
        (ax_traj, "(d) trajectory: cross-track e (m) vs along-track (m)", "along-track (m)"),
        (ax_rud, "(e) rudder delta (deg)", "t (s)"),
        (ax_d, "(f) yaw disturbance: true vs estimated (rad/s^2)", "t (s)"),
    ]
    for ax, title, xlabel in panels:
        ax.set_title(title)
        ax.set_xlabel(xlabel)
        ax.grid(True, lw=0.3)
    ax_e.legend(fontsize=8)
    ax_d.legend(fontsize=7)
    fig.suptitle("Fig. 6 scenario: K = 24.1592, T = 0.4073 s, U = 1.55 m/s, d = 2 sin(2 pi 0.1 t), dt = 0.08 s")
    fig.savefig(path, dpi=110)
    plt.close(fig)
