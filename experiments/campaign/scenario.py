"""What a run's spec row means for the simulator and the controllers: its sim config (``sim/default.toml``, read
once per process, with the run's boat, sea, seed and home), its path, its time limit and the controllers' model of
the boat. Shared by both fidelities (``experiments.campaign.run``, ``experiments.campaign.sitl``).
"""

from __future__ import annotations

import functools
from typing import Any

from autopilot.nomoto import NomotoModel
from autopilot.path import WaypointPath
from experiments.campaign.spec import SEA_CHOICE_KEYS, SEA_KEYS, RunSpec
from sim.config import SimConfig, load_config, with_overrides
from usvcore.geo import LocalFrame

_DURATION_MARGIN_S = 60.0


@functools.lru_cache(maxsize=1)
def _base_config() -> SimConfig:
    return load_config()


def sim_config(run: RunSpec) -> SimConfig:
    """The simulator configuration of a run: ``sim/default.toml`` with the run's boat, sea, seed and home."""
    sections: dict[str, dict[str, Any]] = {"environment": {}, "sensors": {}}
    for key, value in run.sea:
        section = SEA_CHOICE_KEYS[key][0] if key in SEA_CHOICE_KEYS else SEA_KEYS[key][0]
        if section in sections:
            sections[section][key] = value
    lat, lon = run.mission.home
    top: dict[str, Any] = {"seed": run.seed, "home_lat_deg": lat, "home_lon_deg": lon}
    return with_overrides(_base_config(), vessel={"model": run.boat}, environment=sections["environment"],
                          sensors=sections["sensors"], **top)  # fmt: skip


def mission_path(run: RunSpec) -> WaypointPath:
    """The mission's path from home, in the simulator's North-East frame around home."""
    return WaypointPath.from_mission(run.mission.items, LocalFrame(*run.mission.home), include_home=True)


def max_duration_s(run: RunSpec, path: WaypointPath, cruise_m_s: float) -> float:
    """The run's simulated-time limit: the spec's, else twice the path at cruise speed plus a minute."""
    if run.max_duration_s is not None:
        return run.max_duration_s
    return 2.0 * path.length_m / cruise_m_s + _DURATION_MARGIN_S


def controller_model(run: RunSpec, config: SimConfig) -> NomotoModel:
    """The controllers' Nomoto model: the boat's nominal K, T at cruise speed, times the run's mismatch factors."""
    v = config.vessel
    return NomotoModel(K=v.K_1_s * run.sea_value("K_factor", 1.0), T=v.T_s * run.sea_value("T_factor", 1.0),
                       U=v.cruise_speed_m_s)  # fmt: skip
