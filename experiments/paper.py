"""The paper's Fig. 6 study: five controllers side by side on the nonlinear kinematics, figure and metrics tables.

Controllers: the paper's MPC with its disturbance observer, the same MPC without the observer, the LOS + PID
baseline (on the raw measurements, and on the recommended configuration's Kalman filter estimate, the fair
comparison under noise), and the project's recommended configuration (whose MPC sees that estimate). Scenarios:
Fig. 6 (literal K, sinusoidal yaw disturbance) and, beyond the paper, a steady 0.2 m/s cross current and a constant
yaw disturbance. Cases (one table row per controller and case): perfect measurements as in the paper; white noise of
0.5 m on the cross-track error, 1 deg on the heading and 0.5 deg/s on the gyro at every 0.08 s sample (an ordinary
GNSS without filtering); the same noise on the physical-K boat (K = 0.42 1/s), whose disturbances are scaled by its
K so that they ask for the same rudder as on the literal-K boat. Each controller's estimator is told the case's
noise (``experiments.closed_loop.sensor_model``).
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from autopilot.config import HEU3, HEU3_PAPER
from autopilot.controller_config import LOS_PID_BASELINE, PAPER, RECOMMENDED, ControllerConfig
from autopilot.nomoto import NomotoModel
from experiments.closed_loop import (
    LosPidPilot,
    Metrics,
    MpcPilot,
    Pilot,
    Scenario,
    SensorNoise,
    SimulationResult,
    YawDisturbance,
    compute_metrics,
    paper_disturbance,
    sensor_model,
    simulate,
)

#: metrics "after" this time, and the band the cross-track error must settle in
AFTER_S = 60.0
BAND_M = 0.5
#: beyond-the-paper scenarios
CROSS_CURRENT_M_S = 0.2
CONSTANT_YAW_DISTURBANCE = 1.0
#: the noisy case: white noise at every sample on (r, psi_bar, e), an ordinary GNSS and MEMS gyro without filtering
NOISE = SensorNoise(yaw_rate_std_rad_s=math.radians(0.5), heading_std_rad=math.radians(1.0), cross_track_std_m=0.5)


@dataclass(frozen=True)
class Case:
    """Measurements and boat of one set of table rows."""

    name: str
    plant: NomotoModel
    noise: SensorNoise


#: the table's cases: the paper's (ideal), noisy on the literal-K boat, noisy on the physical-K boat
CASES = (
    Case("ideal", HEU3_PAPER, SensorNoise()),
    Case("noisy", HEU3_PAPER, NOISE),
    Case("noisy, physical K", HEU3, NOISE),
)


@dataclass(frozen=True)
class ControllerEntry:
    name: str
    make: Callable[[NomotoModel, SensorNoise], Pilot]


def controllers() -> list[ControllerEntry]:
    """The five controllers compared, built for the model the controller believes in and the noise it is told."""

    def mpc(name: str, config: ControllerConfig) -> ControllerEntry:
        def make(model: NomotoModel, noise: SensorNoise) -> Pilot:
            return MpcPilot(model, config, name, sensors=sensor_model(noise, config.sample_time_s))

        return ControllerEntry(name, make)

    return [
        mpc("MPC + observer (paper)", PAPER),
        mpc("MPC, no observer", PAPER.with_(use_observer=False)),
        ControllerEntry("LOS + PID", lambda m, noise: LosPidPilot(m, LOS_PID_BASELINE)),
        ControllerEntry(
            "LOS + PID on the estimate",
            lambda m, noise: LosPidPilot(
                m, LOS_PID_BASELINE, "LOS + PID on the estimate", sensors=sensor_model(noise, RECOMMENDED.sample_time_s)
            ),
        ),  # fmt: skip
        mpc("recommended", RECOMMENDED),
    ]


def scaled(disturbance: YawDisturbance, plant: NomotoModel) -> YawDisturbance:
    """A yaw disturbance of the literal-K boat scaled to ``plant``'s K: the same rudder counters it (d T / K)."""
    ratio = plant.K / HEU3_PAPER.K
    return YawDisturbance(disturbance.amplitude * ratio, disturbance.frequency_rad_s, disturbance.bias * ratio)


def fig6_scenario(
    duration_s: float = 120.0, plant: NomotoModel = HEU3_PAPER, noise: SensorNoise | None = None
) -> Scenario:
    """Fig. 6: literal K, T, U, 0.08 s, start (0, -45/57.3, 15), d = 2 sin(2 pi 0.1 t) (scaled to another K)."""
    return Scenario(plant=plant, duration_s=duration_s, disturbance=scaled(paper_disturbance(), plant),
                    noise=noise if noise is not None else SensorNoise())  # fmt: skip


def cross_current_scenario(
    duration_s: float = 120.0, plant: NomotoModel = HEU3_PAPER, noise: SensorNoise | None = None
) -> Scenario:
    """Fig. 6's start, no yaw disturbance, a steady current pushing the boat across the path."""
    return Scenario(
        plant=plant,
        duration_s=duration_s,
        disturbance=YawDisturbance(),
        cross_current_m_s=CROSS_CURRENT_M_S,
        noise=noise if noise is not None else SensorNoise(),
    )


def constant_yaw_scenario(
    duration_s: float = 120.0, plant: NomotoModel = HEU3_PAPER, noise: SensorNoise | None = None
) -> Scenario:
    """Fig. 6's start with a constant yaw disturbance (e.g. a steady wind moment; scaled to another K)."""
    return Scenario(plant=plant, duration_s=duration_s,
                    disturbance=scaled(YawDisturbance(bias=CONSTANT_YAW_DISTURBANCE), plant),
                    noise=noise if noise is not None else SensorNoise())  # fmt: skip


@dataclass(frozen=True)
class StudyRow:
    """One controller's results in one case."""

    controller: str
    case: str
    fig6: Metrics
    cross_current_steady_m: float
    constant_yaw_steady_m: float


@dataclass(frozen=True)
class PaperStudy:
    rows: list[StudyRow]
    runs: dict[str, SimulationResult]  # Fig. 6 runs (ideal case) by controller name
    duration_s: float


def run_study(duration_s: float = 120.0, cases: tuple[Case, ...] = CASES) -> PaperStudy:
    """Run every controller on the three scenarios in every case (the controllers use the plant's own model)."""
    rows, runs = [], {}
    for case in cases:
        for entry in controllers():
            plant, noise = case.plant, case.noise

            def pilot(entry: ControllerEntry = entry, plant: NomotoModel = plant, noise: SensorNoise = noise) -> Pilot:
                return entry.make(plant, noise)

            fig6 = simulate(fig6_scenario(duration_s, plant, noise), pilot())
            current = simulate(cross_current_scenario(duration_s, plant, noise), pilot())
            constant = simulate(constant_yaw_scenario(duration_s, plant, noise), pilot())
            if case is cases[0]:
                runs[entry.name] = fig6
            rows.append(
                StudyRow(
                    controller=entry.name,
                    case=case.name,
                    fig6=compute_metrics(fig6, BAND_M, AFTER_S),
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
    Column("case", "case", None, lambda r: r.case),
    Column("settling_s", "settles in 0.5 m at (s)", "{:.1f}", lambda r: r.fig6.settling_time_s),
    Column("first_entry_s", "first within 0.5 m (s)", "{:.1f}", lambda r: r.fig6.first_entry_s),
    Column("overshoot_m", "overshoot (m)", "{:.2f}", lambda r: r.fig6.overshoot_m),
    Column("rms_after_settling_m", "RMS after settling (m)", "{:.3f}", lambda r: r.fig6.rms_after_settling_m),
    Column("max_after_settling_m", "max after settling (m)", "{:.3f}", lambda r: r.fig6.max_after_settling_m),
    Column("rms_after_60s_m", "RMS after 60 s (m)", "{:.3f}", lambda r: r.fig6.rms_after_m),
    Column("max_after_60s_m", "max after 60 s (m)", "{:.3f}", lambda r: r.fig6.max_after_m),
    Column("rudder_rate_rms_deg_s", "rudder rate RMS (deg/s)", "{:.2f}", lambda r: r.fig6.rudder_rate_rms_deg_s),
    Column(
        "rudder_travel_deg_per_min",
        "rudder travel (deg/min)",
        "{:.0f}",
        lambda r: 60.0 * r.fig6.rudder_travel_deg_per_s,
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
        "cases": [{"name": c.name, "plant": asdict(c.plant), "noise": asdict(c.noise)} for c in CASES],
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
