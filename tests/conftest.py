"""Suite-wide collection order: the files that take longest start first.

``make test`` runs four workers on two cores with ``--dist loadfile`` (a file's tests share its module fixtures,
often one simulator) and ``--no-loadscope-reorder``, so the workers take files in collection order. Most of the
suite waits on real time (radios at 1x, timeouts, browsers), not on the CPU: a fresh-clone run on two workers used
1,203 s of CPU in 2,118 s of test time. Started last, a two-minute file keeps one worker busy while the others idle;
started first, the short files fill in around it. The list is measured (per file, seconds and CPU seconds of a
fresh-clone run, RUSAGE_SELF + RUSAGE_CHILDREN), longest first, but ordered so that the files running side by side
mix those that mostly wait with those that mostly compute: the first four use about 1.2 cores together, and the
ratio test (which flies again at half its speed-up when its companion is starved of CPU) starts beside them, not
beside the whole-load stop test. A file not named keeps its place after them. A stale list costs time, never
correctness."""

from __future__ import annotations

import pytest

#: (seconds, CPU share) per file in the last fresh-clone run
SLOW_FILES = (
    "tests/experiments/test_campaign.py",  # 164 s, 0.33
    "tests/companion/test_ratio.py",  # 134 s, 0.43
    "tests/sim/test_geofence.py",  # 83 s, 0.17
    "tests/web/test_radio_upload.py",  # 66 s, 0.23
    "tests/stack/test_full_stack.py",  # 98 s, 0.77
    "tests/web/test_browser.py",  # 82 s, 0.70
    "tests/web/test_stream_rates.py",  # 57 s, 0.14
    "tests/web/test_link_loss_mission.py",  # 51 s, 0.20
    "tests/companion/test_missions_flown.py",  # 69 s, 1.00
    "tests/web/test_stop_process.py",  # 116 s, 1.05
    "tests/web/test_link_quality.py",  # 49 s, 0.20
    "tests/companion/test_station_hold.py",  # 57 s, 0.62
    "tests/gcs/test_mission_system.py",  # 46 s, 0.15
    "tests/companion/test_safety.py",  # 43 s, 0.55
    "tests/sim/test_hostile_values.py",  # 42 s, 0.31
    "tests/stack/test_full_stack_radio.py",  # 38 s, 0.52
    "tests/web/test_companion_log_fetch.py",  # 39 s, 0.42
    "tests/gcs/test_cli.py",  # 36 s, 0.69
    "tests/gcs/test_hostile_vehicle.py",  # 34 s, 0.31
    "tests/web/test_browser_ui.py",  # 33 s, 0.87
    "tests/companion/test_identify_vehicle.py",  # 29 s, 0.28
    "tests/web/test_schemathesis.py",  # 30 s, 1.00
    "tests/web/test_credential_end.py",  # 26 s, 0.37
    "tests/web/test_browser_tlogs.py",  # 29 s, 0.65
    "tests/gcs/test_connection.py",  # 23 s, 0.16
    "tests/web/test_fleet.py",  # 28 s, 0.62
    "tests/web/test_browser_fence.py",  # 27 s, 0.61
    "tests/web/test_api_vehicles.py",  # 26 s, 0.63
    "tests/stack/test_signing.py",  # 22 s, 0.56
)


def pytest_collection_modifyitems(session: pytest.Session, config: pytest.Config, items: list[pytest.Item]) -> None:
    rank = {path: k for k, path in enumerate(SLOW_FILES)}
    items.sort(key=lambda item: rank.get(item.nodeid.split("::", 1)[0], len(rank)))  # stable: the rest keep order
