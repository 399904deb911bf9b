"""The companion's contract (``usvcore.companion_contract``) against MAVLink's own numbers and Rover's modes."""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from usvcore import companion_contract as contract
from usvcore.rover_modes import RoverMode


def test_the_numbers_are_mavlinks():
    assert contract.COMPONENT_ID == mavlink.MAV_COMP_ID_ONBOARD_COMPUTER
    assert contract.HEARTBEAT_TYPE == mavlink.MAV_TYPE_ONBOARD_CONTROLLER


def test_each_back_end_has_one_custom_mode_and_a_rover_mode():
    assert set(contract.BACKEND_CUSTOM_MODE) == set(contract.BACKEND_FC_MODE)
    assert {v: k for k, v in contract.BACKEND_OF_CUSTOM_MODE.items()} == contract.BACKEND_CUSTOM_MODE
    assert all(name in RoverMode.__members__ for name in contract.BACKEND_FC_MODE.values())


def test_value_names_fit_named_value_float():
    assert all(0 < len(name) <= 10 for name in contract.TELEMETRY_NAMES)
    assert len(set(contract.TELEMETRY_NAMES)) == len(contract.TELEMETRY_NAMES)


def test_the_cross_track_uncertainty_is_checked_where_it_enters():
    import math

    import pytest

    assert contract.xte_sd_m(0.42) == 0.42 and contract.xte_sd_m(0.0) == 0.0
    assert contract.xte_sd_m(contract.XTE_SD_NONE) is None
    assert contract.XTE in contract.TELEMETRY_NAMES and contract.XTE_SD in contract.TELEMETRY_NAMES
    for bad in (math.nan, math.inf, -0.5, contract.XTE_SD_MAX_M * 2):
        with pytest.raises(ValueError, match="xte_sd_m .* is no standard deviation"):
            contract.xte_sd_m(bad)
