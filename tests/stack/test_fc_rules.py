"""stack.fc_rules: what is wrong with a flight controller's parameters for this deployment (pure)."""

from __future__ import annotations

import pytest

from stack.fc_rules import Expectations, RuleSeverity, check_params, has_errors

GOOD = {"SYSID_THISMAV": 1, "SYSID_MYGCS": 255, "FS_GCS_ENABLE": 1, "FS_TIMEOUT": 5, "FS_ACTION": 2,
        "RC_OVERRIDE_TIME": 3, "CRUISE_SPEED": 1.55, "WP_SPEED": 0, "CRUISE_THROTTLE": 40, "ARMING_CHECK": 1,
        "FRAME_CLASS": 2}  # fmt: skip
YAW = Expectations(system_id=1, gcs_system_id=255, backend="yaw-rate")
STEER = Expectations(system_id=1, gcs_system_id=255, backend="steering")


def errors(params, expect=YAW):
    return {(f.param, f.severity) for f in check_params(params, expect) if f.severity is not RuleSeverity.OK}


@pytest.mark.parametrize("expect", [YAW, STEER])
def test_a_well_set_boat_has_nothing_wrong(expect):
    findings = check_params(GOOD, expect)
    assert not has_errors(findings) and errors(GOOD, expect) == set()
    assert {"SYSID_MYGCS", "FS_GCS_ENABLE", "FS_ACTION"} <= {f.param for f in findings}


@pytest.mark.parametrize(
    ("changes", "expect", "wrong", "text"),
    [
        ({"FS_GCS_ENABLE": 0}, YAW, ("FS_GCS_ENABLE", RuleSeverity.ERROR), "GCS failsafe off"),
        ({"FS_ACTION": 0}, YAW, ("FS_ACTION", RuleSeverity.ERROR), "does nothing"),
        ({"FS_TIMEOUT": 30}, YAW, ("FS_TIMEOUT", RuleSeverity.WARNING), "30 s unwatched"),
        ({"SYSID_MYGCS": 254}, YAW, ("SYSID_MYGCS", RuleSeverity.ERROR), "shore app's system id 255"),
        ({"SYSID_THISMAV": 2}, YAW, ("SYSID_THISMAV", RuleSeverity.ERROR), "expects system 1"),
        ({"RC_OVERRIDE_TIME": -1}, STEER, ("RC_OVERRIDE_TIME", RuleSeverity.ERROR), "never time out"),
        ({"RC_OVERRIDE_TIME": 0}, STEER, ("RC_OVERRIDE_TIME", RuleSeverity.ERROR), "disables RC override"),
        ({"RC_OVERRIDE_TIME": 10}, STEER, ("RC_OVERRIDE_TIME", RuleSeverity.WARNING), "for 10 s"),
        ({"CRUISE_SPEED": 0}, YAW, ("CRUISE_SPEED", RuleSeverity.ERROR), "both 0"),
        ({"CRUISE_THROTTLE": 0}, YAW, ("CRUISE_THROTTLE", RuleSeverity.ERROR), "feed-forward"),
        ({"FRAME_CLASS": 1}, YAW, ("FRAME_CLASS", RuleSeverity.WARNING), "not 2 (boat)"),
        ({"ARMING_CHECK": 0}, YAW, ("ARMING_CHECK", RuleSeverity.WARNING), "pre-arm checks off"),
        ({"FENCE_ENABLE": 0}, YAW, ("FENCE_ENABLE", RuleSeverity.WARNING), "fence off"),
        ({"FENCE_ENABLE": 1, "FENCE_ACTION": 0}, YAW, ("FENCE_ACTION", RuleSeverity.WARNING), "report only"),
        ({"FENCE_ENABLE": 1, "FENCE_ACTION": 9}, YAW, ("FENCE_ACTION", RuleSeverity.WARNING), "(0-6)"),
    ],
)
def test_each_wrong_setting_is_named_with_why(changes, expect, wrong, text):
    findings = check_params({**GOOD, **changes}, expect)
    assert errors({**GOOD, **changes}, expect) == {wrong}
    finding = next(f for f in findings if f.param == wrong[0])
    assert text in finding.message and str(finding).startswith(wrong[1].value)
    assert findings[0].severity is wrong[1]  # the worst comes first


def test_override_time_does_not_matter_for_guided_and_speed_does_not_for_steering():
    assert errors({**GOOD, "RC_OVERRIDE_TIME": -1}, YAW) == set()
    assert errors({**GOOD, "CRUISE_SPEED": 0}, STEER) == set()


def test_newer_firmware_gcs_id_name_and_missing_parameters():
    renamed = {k: v for k, v in GOOD.items() if k != "SYSID_MYGCS"} | {"MAV_GCS_SYSID": 255}
    assert errors(renamed) == set()
    bare = {"SYSID_THISMAV": 1}
    error = RuleSeverity.ERROR
    assert {("SYSID_MYGCS", error), ("FS_GCS_ENABLE", error), ("CRUISE_SPEED", error)} == errors(bare)
    assert "absent" in str(next(f for f in check_params(bare, YAW) if f.param == "FS_GCS_ENABLE"))


@pytest.mark.parametrize(("action", "text"), [(1, "RTL (or Hold)"), (3, "SmartRTL (or RTL, or Hold)"),
                                              (4, "SmartRTL (or Hold)"), (5, "disarms"), (6, "Loiter (or Hold)")])
def test_fence_actions_are_named_as_rover_documents_them(action, text):
    findings = check_params({**GOOD, "FENCE_ENABLE": 1, "FENCE_ACTION": action}, YAW)
    fence = next(f for f in findings if f.param == "FENCE_ACTION")
    assert fence.severity is RuleSeverity.OK and text in fence.message
