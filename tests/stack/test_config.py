"""stack.config: the deployment file, dotted overrides, and errors naming the key."""

from __future__ import annotations

from dataclasses import fields
from pathlib import Path

import pytest

from stack.config import DEFAULT_CONFIG_PATH, ConfigError, DeployConfig, listening_twin, load_config
from stack.parts import OutputReady, PartUnavailable, companion_spec, plan, shore_spec, sim_spec

DEPLOY = DEFAULT_CONFIG_PATH.parent


def test_sim_file_is_the_defaults_and_shows_every_key():
    assert load_config() == DeployConfig()
    text = DEFAULT_CONFIG_PATH.read_text()
    for section in fields(DeployConfig):
        for f in fields(getattr(DeployConfig(), section.name)):
            if f.name in ("settings", "params", "home"):
                continue
            assert any(line.startswith(f"{f.name} = ") for line in text.splitlines()), f"{section.name}.{f.name}"


def test_rover_example_is_a_real_boat_on_serial_with_no_simulator():
    config = load_config(DEPLOY / "rover.example.toml")
    assert not config.sim.enabled
    assert config.vehicle.companion.startswith("/dev/") and config.vehicle.shore.startswith("/dev/")
    text = (DEPLOY / "rover.example.toml").read_text()
    for param in ("SYSID_MYGCS", "FS_GCS_ENABLE", "FS_TIMEOUT", "FS_ACTION", "RC_OVERRIDE_TIME", "GUIDED"):
        assert param in text


def test_the_simulator_listens_where_the_clients_connect():
    config = load_config(overrides=["vehicle.shore=udpout:127.0.0.1:20001", "vehicle.companion=tcp:127.0.0.1:20002"])
    argv = sim_spec(config).argv
    assert "udpin:127.0.0.1:20001" in argv and "tcpin:127.0.0.1:20002" in argv
    assert companion_spec(config).argv[3:5] == ("--fc", "tcp:127.0.0.1:20002")
    assert shore_spec(config).argv[2:4] == ("--vehicle", "udpout:127.0.0.1:20001")


def test_sim_settings_and_params_reach_the_simulator(tmp_path):
    config = load_config(overrides=[f"stack.state_dir={tmp_path}", "sim.settings.environment.current_speed_m_s=0.2",
                                    "sim.params.FS_ACTION=1", "sim.model=nomoto", "sim.home=[47.66, -122.1]"])
    argv = sim_spec(load_config(overrides=["sim.truth_hz=10"])).argv
    assert argv[argv.index("--truth-hz") + 1] == "10"
    spec = sim_spec(config)
    assert "environment.current_speed_m_s=0.2" in spec.argv and 'vessel.model="nomoto"' in spec.argv
    assert "--home=47.66,-122.1" in spec.argv and "--truth-hz" not in spec.argv
    (path, text), = spec.files
    assert path == tmp_path / "sim-params.json"
    assert '"FS_ACTION": 1' in text and '"SYSID_MYGCS": 255' in text and '"FS_GCS_ENABLE": 1' in text


def test_the_shore_link_can_run_through_a_simulated_radio_and_does_not_by_default():
    assert not any("radio=" in arg for arg in sim_spec(load_config()).argv)
    config = load_config(overrides=['sim.shore_radio="sik:loss=0.1,latency_ms=120"'])
    argv = sim_spec(config).argv
    assert "udpin:127.0.0.1:14550,radio=sik:loss=0.1,latency_ms=120" in argv
    assert "udpin:127.0.0.1:14551" in argv  # the companion keeps its own wire
    assert shore_spec(config).argv[2:4] == ("--vehicle", "udpout:127.0.0.1:14550")


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("shore.port=0", "shore.port = 0 is out of range: allowed [1, 65535]"),
        ("shore.port=abc", "shore.port = 'abc' must be an integer"),
        ("shore.prt=1", "unknown key 'shore.prt' (did you mean 'port'?); allowed keys in shore: config, db, enabled"),
        ("shore.stop_port=8000", "shore.stop_port = shore.port = 8000: the stop listener needs a port of its own"),
        ("companion.backend=rudder", "companion.backend = 'rudder' is not one of 'yaw-rate', 'steering'"),
        ("vehicle.shore=udp:nowhere", "vehicle.shore = 'udp:nowhere' is not a connection"),
        ("vehicle.shore=udpout:127.0.0.1:70000", "port 70000 is not in 1..65535"),
        ("vehicle.companion=/dev/ttyUSB0", "vehicle.companion = '/dev/ttyUSB0': with sim.enabled"),
        ("vehicle.companion=udpout:127.0.0.1:14550", "must be different addresses"),
        ("sim.speedup=nan", "sim.speedup = nan is out of range: allowed [0.1, 1000.0] x"),
        ("sim.enabled=1", "sim.enabled = 1 must be true or false"),
        ("sim.home=[95, 0]", "sim.home = [95, 0] must be [LAT, LON]"),
        ("sim.shore_radio=sik:los=0.1", "sim.shore_radio = 'sik:los=0.1': radio 'sik:los=0.1': unknown option 'los'"),
        ("sim.shore_radio=xbee", "sim.shore_radio = 'xbee': radio 'xbee': unknown radio model 'xbee'"),
        ("sim.shore_radio=1", "sim.shore_radio = 1 must be a string"),
        ("sim.params.fs_action=1", "'fs_action' is not a parameter name"),
        ("sim.params.FS_ACTION=\"two\"", "sim.params.FS_ACTION = 'two' must be a finite number"),
        ("sim.params.SYSID_MYGCS=254", "differs from vehicle.gcs_system_id = 255"),
        ("vehicle.system_id=3", "the simulator is system 1"),
        ("stack.ready_timeout_s=0", "stack.ready_timeout_s = 0.0 is out of range: allowed [1.0, 3600.0] s"),
        ("nosection=1", "must be 'section.name'"),
        ("shore", "must look like 'section.key=value'"),
    ],
)
def test_bad_overrides_name_the_key(override, message):
    with pytest.raises(ConfigError) as caught:
        load_config(overrides=[override])
    assert message in str(caught.value) and override in str(caught.value)


def test_bad_files_name_the_file_and_the_key(tmp_path: Path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[shore]\nport = 'x'\n")
    with pytest.raises(ConfigError, match=r"bad.toml: shore.port = 'x' must be an integer"):
        load_config(bad)
    bad.write_text("[shroe]\n")
    with pytest.raises(ConfigError, match=r"unknown section \[shroe\] \(did you mean \[shore\]\?\)"):
        load_config(bad)
    bad.write_text("[shore\n")
    with pytest.raises(ConfigError, match="is not valid TOML"):
        load_config(bad)
    with pytest.raises(ConfigError, match="cannot read deployment config"):
        load_config(tmp_path / "missing.toml")


def test_a_real_fc_is_not_listened_for_by_the_companion_probe():
    config = load_config(DEPLOY / "rover.example.toml")
    assert companion_spec(config).ready == OutputReady("usv-autopilot: ready")
    assert listening_twin("x", "udpout:10.0.0.1:5") == "udpin:10.0.0.1:5"
    with pytest.raises(ConfigError, match="udpout:HOST:PORT or tcp:HOST:PORT"):
        listening_twin("x", "udpin:0.0.0.0:14550")


def test_a_part_missing_from_the_checkout_is_named_with_what_provides_it(monkeypatch):
    config = DeployConfig()
    spec = shore_spec(config)
    monkeypatch.setattr(type(spec), "missing", lambda self: f"{self.name}: not here" if self.name == "shore" else None)
    with pytest.raises(PartUnavailable, match="shore: not here.*--set companion.enabled=false"):
        plan(config, "up")
    assert [s.name for s in plan(config, "boat")] == ["sim", "companion"]
    assert shore_spec(config).argv[1] == "web"
    with pytest.raises(PartUnavailable, match="every part of 'shore' is disabled"):
        plan(load_config(overrides=["shore.enabled=false"]), "shore")


def test_without_the_deploy_folder_the_defaults_are_the_bundled_simulator(monkeypatch, tmp_path):
    monkeypatch.setattr("stack.config.DEFAULT_CONFIG_PATH", tmp_path / "absent.toml")
    assert load_config() == DeployConfig()
    assert load_config(overrides=["shore.port=8123"]).shore.port == 8123
    with pytest.raises(ConfigError, match="cannot read deployment config"):
        load_config(tmp_path / "absent.toml")  # a file asked for by name must exist
