"""The parameter table: ranges, types, persistence, and files that are broken."""

from __future__ import annotations

import json

import pytest

from sim.nav_params import NavParams
from sim.params import PARAM_TABLE, ParamRefused, ParamStore, param_id_text


def test_table_names_fit_mavlink_and_defaults_match_the_navigator():
    names = [p.name for p in PARAM_TABLE]
    assert len(names) == len(set(names)) and all(len(n) <= 16 for n in names)
    store = ParamStore()
    nav = NavParams()
    assert store["NAVL1_PERIOD"] == nav.l1_period_s and store["ATC_STR_RAT_FF"] == nav.str_rat_ff
    assert store["CRUISE_THROTTLE"] == pytest.approx(nav.cruise_throttle * 100)
    required = "SYSID_THISMAV SYSID_MYGCS FS_GCS_ENABLE FS_TIMEOUT FS_ACTION WP_RADIUS NAVL1_DAMPING CRUISE_SPEED"
    required += " WP_SPEED RC_OVERRIDE_TIME ATC_STR_RAT_P SR0_POSITION SR3_EXTRA1"
    assert set(required.split()) <= set(names)


@pytest.mark.parametrize(
    ("name", "value", "message"),
    [
        ("WP_RADIUS", 0.0, r"WP_RADIUS: 0 is outside the allowed range \[0.1, 100\]"),
        ("SYSID_MYGCS", 256, r"SYSID_MYGCS: 256 is outside"),
        ("SYSID_MYGCS", 3.5, r"SYSID_MYGCS: 3.5 is not an integer"),
        ("FS_TIMEOUT", float("nan"), r"FS_TIMEOUT: nan is not a finite number"),
        ("NOPE", 1.0, r"unknown parameter 'NOPE'"),
    ],
)
def test_refused_sets_name_the_parameter(name, value, message):
    store = ParamStore()
    with pytest.raises(ParamRefused, match=message):
        store.set(name, value)


def test_set_persists_and_reloads_only_changed_values(tmp_path):
    path = tmp_path / "state" / "params.json"
    store = ParamStore(path)
    changes: list[tuple[str, float]] = []
    store.on_change(lambda name, value: changes.append((name, value)))
    assert store.set("SYSID_MYGCS", 254.0) == 254.0
    store.set("WP_RADIUS", 3.0)
    store.set("WP_RADIUS", 3.0)  # no change: no second notification
    assert changes == [("SYSID_MYGCS", 254.0), ("WP_RADIUS", 3.0)]
    saved = json.loads(path.read_text())
    assert saved == {"version": 1, "params": {"SYSID_MYGCS": 254.0, "WP_RADIUS": 3.0}}
    again = ParamStore(path)
    assert again.get_int("SYSID_MYGCS") == 254 and again["WP_RADIUS"] == 3.0


@pytest.mark.parametrize("content", ["{not json", '["a list"]', '{"version": 7, "params": {}}', "\udcff"])
def test_corrupt_file_is_kept_aside_and_defaults_used(tmp_path, content):
    path = tmp_path / "params.json"
    path.write_bytes(content.encode("utf-8", errors="surrogateescape"))
    warnings: list[str] = []
    store = ParamStore(path, warn=warnings.append)
    assert store["WP_RADIUS"] == 2.0
    assert len(warnings) == 1 and str(path) in warnings[0] and "params.json.bad" in warnings[0]
    assert (tmp_path / "params.json.bad").read_bytes() == content.encode("utf-8", errors="surrogateescape")
    store.set("WP_RADIUS", 4.0)  # and the store writes a fresh, valid file
    assert ParamStore(path)["WP_RADIUS"] == 4.0


def test_bad_entries_in_a_good_file_are_skipped_with_a_warning(tmp_path):
    path = tmp_path / "params.json"
    path.write_text(json.dumps({"version": 1, "params": {"WP_RADIUS": 500, "BOGUS": 1, "FS_TIMEOUT": 7}}))
    warnings: list[str] = []
    store = ParamStore(path, warn=warnings.append)
    assert store["WP_RADIUS"] == 2.0 and store["FS_TIMEOUT"] == 7.0
    assert any("WP_RADIUS" in w and "keeping default" in w for w in warnings)
    assert any("unknown parameter 'BOGUS'" in w for w in warnings)


def test_index_lookup_and_param_id_text():
    store = ParamStore()
    index = store.index_of("FS_ACTION")
    assert store.by_index(index).name == "FS_ACTION"
    with pytest.raises(ParamRefused, match="parameter index 9999"):
        store.by_index(9999)
    assert param_id_text(b"WP_RADIUS\x00\x00\x00") == "WP_RADIUS" and param_id_text("FS_ACTION") == "FS_ACTION"


def test_an_unwritable_file_keeps_values_in_memory_with_a_warning(tmp_path):
    blocker = tmp_path / "not-a-dir"
    blocker.write_text("a file where the state directory should be")
    warnings: list[str] = []
    store = ParamStore(blocker / "params.json", warn=warnings.append)
    assert store.set("WP_RADIUS", 5.0) == 5.0 and store["WP_RADIUS"] == 5.0
    assert len(warnings) == 1 and "could not be written" in warnings[0]
