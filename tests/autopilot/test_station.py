"""Station keeping (autopilot.station): the hold in closed loop on the simulated 3-DOF boat, in-process
(experiments.station_keeping), and the checks where its values enter."""

from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot.config import HEU3
from autopilot.controller_config import RECOMMENDED
from autopilot.follower import NavSample
from autopilot.station import HOLD_APPROACH_M, AlongTrackEstimator, StationKeeper, StationSettings, scaled_model
from experiments.station_keeping import fly_loiter, fly_station_keeper, station_config
from usvcore.sensors import sensor_preset

CALM_AIR = {"wind_speed_m_s": 0.0, "gust_std_m_s": 0.0}


def _keeper() -> StationKeeper:
    return StationKeeper(HEU3, RECOMMENDED, sensor_preset("rtk"), cruise_speed_m_s=HEU3.U)


def test_the_hold_brings_the_boat_from_its_approach_onto_the_point_in_a_current():
    # most of the error is the first minute: the line is laid into the current 20 s into the hold and the slow boat
    # then turns onto it; the last 40 s are within a few decimetres
    run = fly_station_keeper(station_config("rtk", 1, **CALM_AIR))
    assert run.distance_m[0] == pytest.approx(HOLD_APPROACH_M, abs=0.1)
    assert run.rms_m < 2.0 and run.max_m < 5.0
    late = run.distance_m[run.time_s > run.time_s[-1] - 40.0]
    assert float(np.sqrt(np.mean(late**2))) < 0.6
    # into the current: it flows east, so the bow ends up pointing west-ish
    heading = math.degrees(float(np.mean(run.heading_rad[run.time_s > run.time_s[-1] - 40.0])))
    assert -120.0 < heading < -60.0, heading
    assert run.wander_rms_m < 0.1  # rtk: the receiver's floor under the hold is centimetres


def test_with_ordinary_gnss_the_run_reports_the_receivers_wander_as_its_floor():
    run = fly_loiter(station_config("gnss", 1, **CALM_AIR))
    # 0.8 m per axis of wander (usvcore/sensors.py): about 1.1 m RMS in expectation, one window's draw around it
    assert 0.3 < run.wander_rms_m < 3.0
    assert run.wander_m.shape == run.distance_m.shape


def test_a_fixed_heading_is_the_hold_line_the_boat_crabs_along():
    # line at -60 deg, the current flowing east: 0.1 m/s of it across the line, stemmed by crabbing some 20 deg
    # further into it (the MPC's offset-free target); measured 1.0 m RMS, heading -79 deg, 2.5 deg std
    run = fly_station_keeper(station_config("rtk", 1, **CALM_AIR), heading_rad=math.radians(-60.0))
    late = run.heading_rad[run.time_s > 60.0]
    assert -90.0 < math.degrees(float(np.mean(late))) < -65.0
    assert math.degrees(float(np.std(late))) < 6.0
    assert run.rms_m < 1.5


def test_the_simulators_loiter_is_measured_beside_it():
    loiter = fly_loiter(station_config("rtk", 1))
    assert 0.5 < loiter.rms_m < 6.0, "the simulator's Loiter drifts inside LOIT_RADIUS and drives back"


def test_scaled_model_keeps_the_non_dimensional_gains():
    slow = scaled_model(HEU3, HEU3.U / 5.0)
    assert pytest.approx(HEU3.K / 5.0) == slow.K and pytest.approx(HEU3.T * 5.0) == slow.T
    assert pytest.approx(HEU3.U / 5.0) == slow.U


def test_along_track_filter_finds_the_set_with_the_boat_still_over_ground():
    settings = StationSettings()
    f = AlongTrackEstimator(settings, sensor_preset("ideal"))
    f.initialise(0.0, 0.0)
    for _ in range(600):  # 60 s at 10 Hz: 0.3 m/s through the water stems a 0.3 m/s set
        f.predict(0.1, 0.3, 1.0)
        f.update_along(0.0)
        f.update_ground_speed(0.0, 1.0)
    assert f.x[2] == pytest.approx(-0.3, abs=0.02)
    assert f.x[1] == pytest.approx(0.3, abs=0.02)


def test_bad_values_are_refused_where_they_enter():
    with pytest.raises(ValueError, match="closing_time_s"):
        StationSettings(closing_time_s=0.0)
    with pytest.raises(ValueError, match="cruise_speed_m_s"):
        StationKeeper(HEU3, RECOMMENDED, sensor_preset("rtk"), cruise_speed_m_s=math.nan)
    keeper = _keeper()
    with pytest.raises(RuntimeError, match="before hold"):
        keeper.step(NavSample(0.0, 0.0, 0.0, heading_rad=0.0), 0.0, 0.0)
    with pytest.raises(ValueError, match="north_m"):
        keeper.hold(math.inf, 0.0)
    with pytest.raises(ValueError, match="heading"):
        keeper.hold(0.0, 0.0, math.nan)
    keeper.hold(0.0, 0.0)
    with pytest.raises(ValueError, match="applied_speed_m_s"):
        keeper.step(NavSample(0.0, 0.0, 0.0, heading_rad=0.0), 0.0, math.nan)
    first = keeper.step(NavSample(1.0, 0.0, 0.0, heading_rad=0.0), 0.0, 0.0)
    assert first.estimate.initialised and math.isfinite(first.command)
    with pytest.raises(ValueError, match="not newer"):
        keeper.step(NavSample(1.0, 0.0, 0.0, heading_rad=0.0), 0.0, 0.0)


def test_without_position_and_heading_the_keeper_waits_with_a_zero_command():
    keeper = _keeper()
    keeper.hold(5.0, 5.0, math.radians(90.0))
    step = keeper.step(NavSample(0.0, heading_rad=0.0), 0.0, 0.0)
    assert step.fallback and step.command == 0.0 and step.speed_m_s == 0.0
    step = keeper.step(NavSample(0.1, 0.0, 0.0, heading_rad=0.0), 0.0, 0.0)
    assert step.heading_rad == pytest.approx(math.radians(90.0)), "a fixed heading lays the line along it"
    assert step.distance_m == pytest.approx(math.hypot(5.0, 5.0), abs=0.1)
