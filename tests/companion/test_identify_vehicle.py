"""identify-vehicle on the simulator: the Nomoto boat's K and T recovered within 5 %; on the 3-DOF boat and the
GUIDED rate loop, models the companion then flies with (``identified`` fixture, used by the mission tests)."""

from __future__ import annotations

import re

import pytest

from autopilot.companion.config import load_config
from sim.config import load_config as load_sim_config
from tests.companion.harness import identify_vehicle


def test_identify_vehicle_recovers_the_nomoto_boats_k_and_t(tmp_path):
    out = tmp_path / "nomoto.toml"
    code, output = identify_vehicle(out, backend="steering", vessel_model="nomoto")  # calm water, ideal sensors
    assert code == 0, output
    config = load_config(out)
    speed = config.cruise_speed_m_s
    vessel = load_sim_config(overrides=['vessel.model="nomoto"']).vessel
    scale = speed / vessel.cruise_speed_m_s  # the simulated Nomoto boat: K = K0 U / U0, T = T0 U0 / U
    assert config.steering.K_1_s == pytest.approx(vessel.K_1_s * scale, rel=0.05)
    assert config.steering.T_s == pytest.approx(vessel.T_s / scale, rel=0.05)
    assert speed == pytest.approx(vessel.cruise_speed_m_s, rel=0.05)
    assert re.search(r"turning circle K = 0\.4\d", output), output  # the circle agrees on K
    assert list((tmp_path / "identify-logs").glob("*-zigzag.csv")), "the maneuver logs are kept"


def test_identified_models_of_the_3dof_boat_and_the_guided_rate_loop(identified):
    steering = load_config(identified["steering"])
    assert steering.backend == "steering"
    # the 3-DOF defaults identify as K ~ 0.52 1/s, T ~ 0.46 s (sim/config.py)
    assert 0.4 < steering.steering.K_1_s < 0.7 and 0.3 < steering.steering.T_s < 0.7
    rate_loop = load_config(identified["yaw-rate"])
    assert rate_loop.backend == "yaw-rate"
    # a closed rate loop: close to unit gain, slower than the rudder
    assert 0.6 < rate_loop.yaw_rate.K < 1.3 and 0.2 < rate_loop.yaw_rate.T_s < 2.0


def test_identify_vehicle_refuses_a_vehicle_in_the_wrong_mode(tmp_path):
    import subprocess
    import sys

    from gcs import Connection, Vehicle
    from sim.process import free_udp_port, start_sim

    shore, companion = free_udp_port(), free_udp_port()
    with start_sim([f"udpin:127.0.0.1:{shore}", f"udpin:127.0.0.1:{companion}"], speedup=5) as _sim, \
            Connection(f"udpout:127.0.0.1:{shore}") as conn:  # fmt: skip
        vehicle = Vehicle.wait(conn, timeout_s=20)
        vehicle.set_mode("MANUAL")
        vehicle.arm()
        done = subprocess.run([sys.executable, "-m", "autopilot", "identify-vehicle", "--fc",
                               f"udpout:127.0.0.1:{companion}", "--backend", "yaw-rate", "--out",
                               str(tmp_path / "x.toml")], capture_output=True, text=True, timeout=120)  # fmt: skip
        vehicle.close()
    assert done.returncode == 1
    assert "not started: mode MANUAL, needs GUIDED" in done.stdout
    assert not (tmp_path / "x.toml").exists()
