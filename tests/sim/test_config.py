"""sim.config: the TOML file, dotted overrides and the errors naming what is wrong."""

from __future__ import annotations

import math
from dataclasses import fields

import pytest

from sim.config import (
    DEFAULT_CONFIG_PATH,
    ConfigError,
    EnvironmentConfig,
    SensorConfig,
    SimConfig,
    VesselConfig,
    load_config,
    with_overrides,
)
from usvcore.boats import HEU3_K_1_S, HEU3_T_S


def test_default_file_equals_the_dataclass_defaults_and_documents_every_key():
    assert load_config() == SimConfig()
    text = DEFAULT_CONFIG_PATH.read_text()
    for cls in (VesselConfig, EnvironmentConfig, SensorConfig):
        for f in fields(cls):
            line = next(line for line in text.splitlines() if line.startswith(f"{f.name} = "))
            assert "#" in line, f"{f.name} has no comment"
    assert SimConfig().vessel.K_1_s == HEU3_K_1_S and SimConfig().vessel.T_s == HEU3_T_S


def test_overrides_parse_toml_values_and_accept_ints_for_floats():
    cfg = load_config(overrides=["environment.current_speed_m_s=0.2", "vessel.model=nomoto", "seed=7",
                                 "vessel.max_speed_m_s=4", 'vessel.model="nomoto"'])  # fmt: skip
    assert cfg.environment.current_speed_m_s == 0.2
    assert cfg.vessel.model == "nomoto"
    assert cfg.seed == 7
    assert cfg.vessel.max_speed_m_s == 4.0 and isinstance(cfg.vessel.max_speed_m_s, float)
    assert cfg.vessel.rudder_limit_rad == pytest.approx(math.radians(35.0))


def test_file_and_overrides(tmp_path):
    path = tmp_path / "boat.toml"
    path.write_text("seed = 3\n[environment]\nwind_speed_m_s = 5.0\n")
    cfg = load_config(path, ["environment.wind_speed_m_s=6.5"])
    assert (cfg.seed, cfg.environment.wind_speed_m_s) == (3, 6.5)
    assert cfg.vessel == VesselConfig()
    path.write_text("[environment]\nwind_speed_m_s = 99\n")
    with pytest.raises(ConfigError, match=r"^boat.toml: environment.wind_speed_m_s = 99.0 is out of range"):
        load_config(path)


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("vessel.colour=red", "override 'vessel.colour=red': unknown key 'vessel.colour'; allowed keys in vessel:"),
        ("vessel.rudder_limit=30", "unknown key 'vessel.rudder_limit' (did you mean 'rudder_limit_deg'?)"),
        ("boat.K_1_s=1", "unknown key 'boat'"),
        (
            "environment.current_speed_m_s=-1",
            "environment.current_speed_m_s = -1.0 is out of range: allowed [0.0, 5.0]",
        ),
        ("environment.current_speed_m_s=fast", "environment.current_speed_m_s = 'fast' must be a number"),
        ("vessel.model=submarine", "vessel.model = 'submarine' is not one of 'nomoto', '3dof'"),
        ("seed=1.5", "seed = 1.5 must be an integer"),
        ("physics_dt_s=nan", "physics_dt_s = nan is out of range"),
        ("vessel.max_speed_m_s=1.0", "vessel.max_speed_m_s = 1.0 must be >= vessel.cruise_speed_m_s = 1.55"),
        ("current_speed_m_s", "must look like 'section.key=value'"),
        ("a.b.c=1", "must be 'section.name' or 'name'"),
        ("vessel=3", "vessel must be a table of settings"),
        ("sensors.gps_noise_m=true", "sensors.gps_noise_m = True must be a number"),
    ],
)
def test_bad_overrides_name_the_key_and_the_allowed_values(override, message):
    with pytest.raises(ConfigError) as err:
        load_config(overrides=[override])
    assert message in str(err.value)


def test_bad_files_are_named(tmp_path):
    with pytest.raises(ConfigError, match="cannot read config file .*missing.toml"):
        load_config(tmp_path / "missing.toml")
    broken = tmp_path / "broken.toml"
    broken.write_text("[vessel\nmodel = 3dof\n")
    with pytest.raises(ConfigError, match="broken.toml' is not valid TOML"):
        load_config(broken)


def test_direct_construction_is_validated_too():
    with pytest.raises(ConfigError, match=r"vessel.rudder_limit_deg = 90.0 is out of range: allowed \[1.0, 60.0\] deg"):
        VesselConfig(rudder_limit_deg=90.0)
    cfg = with_overrides(SimConfig(), vessel={"model": "nomoto"}, seed=5)
    assert (cfg.vessel.model, cfg.seed) == ("nomoto", 5)


def test_with_overrides_is_validated_and_names_the_key():
    with pytest.raises(ConfigError, match="unknown key 'vessel.colour'"):
        with_overrides(SimConfig(), vessel={"colour": "red"})
    with pytest.raises(ConfigError, match="unknown key 'physics_dt'"):
        with_overrides(SimConfig(), physics_dt=0.1)
    with pytest.raises(ConfigError, match=r"environment.wind_speed_m_s = 99.0 is out of range"):
        with_overrides(SimConfig(), environment={"wind_speed_m_s": 99})
    assert with_overrides(SimConfig(), vessel={"max_speed_m_s": 4}).vessel.max_speed_m_s == 4.0
