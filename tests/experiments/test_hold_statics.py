"""The static balance of the still boat (``experiments.hold_statics``): where a hold can exist and where it cannot."""

from __future__ import annotations

import math

import pytest

from experiments.hold_statics import balance_at, lateral_balance
from experiments.station_keeping import station_config
from sim.config import with_overrides

CALM_AIR = {"wind_speed_m_s": 0.0, "gust_std_m_s": 0.0, "wave_height_m": 0.0}


def test_in_a_current_alone_the_boat_holds_bow_into_it_with_the_rudder_midships():
    balance = lateral_balance(station_config("rtk", 1, **CALM_AIR))  # 0.2 m/s flowing east: from the west
    assert math.degrees(balance.heading_rad) == pytest.approx(270.0, abs=0.5)
    assert abs(balance.lateral_force_n) < 1e-6
    assert abs(balance.moment_needed_n_m) < 1e-3
    # the thrust stems the hull's drag at 0.2 m/s through the water (X_u u + X_|u|u u^2 of sim/default.toml)
    assert balance.thrust_n == pytest.approx(8.0 * 0.2 + 4.0 * 0.2**2, rel=0.05)
    assert balance.rudder_margin_n_m > 0.0


def test_the_issue_s_sea_has_no_heading_the_rudder_can_hold():
    config = station_config("rtk", 1)
    balance = lateral_balance(config)
    # the balance lies between the set's direction (west) and the wind's (north)
    assert 270.0 < math.degrees(balance.heading_rad) < 360.0
    assert abs(balance.lateral_force_n) < 1e-6
    assert balance.rudder_margin_n_m < 0.0
    # and a stronger wind needs more
    assert lateral_balance(config, wind_speed_m_s=6.0).rudder_margin_n_m < balance.rudder_margin_n_m


def test_a_heading_off_the_balance_leaves_a_force_across_the_hull():
    config = station_config("rtk", 1, **CALM_AIR)
    north = balance_at(config, 0.0)  # beam-on to a current from the west: pushed to starboard (east)
    assert north.lateral_force_n > 1.0
    assert north.thrust_n == 0.0  # nothing along the hull to stem


def test_the_nomoto_plant_is_refused():
    config = with_overrides(station_config("rtk", 1), vessel={"model": "nomoto"})
    with pytest.raises(ValueError, match="3-DOF"):
        balance_at(config, 0.0)
