"""Suite-wide collection order: the files that take longest start first.

``make test`` runs three workers with ``--dist loadfile`` (a file's tests share its module fixtures, often one
simulator) and ``--no-loadscope-reorder``, so the workers take files in collection order. Started last, a
two-minute file keeps one worker busy while the others idle; started first, the short files fill in around it.
The list is measured (``--durations=0`` of a fresh-clone CI run, seconds per file summed), longest first, except
that the second file is one that mostly waits on a slow radio: the first ones run side by side, and the ratio test
flies ahead of the other tests where allowed (``tests.harness.ahead_of_the_other_tests``) and again at half its
speed-up when its companion is starved of CPU all the same. A file not named keeps its place
after them. A stale list costs time, never correctness."""

from __future__ import annotations

import signal

import pytest

#: longest first, from the per-file sums of a fresh-clone run on two cores
SLOW_FILES = (
    "tests/companion/test_ratio.py",
    "tests/gcs/test_mission_system.py",
    "tests/experiments/test_campaign.py",
    "tests/stack/test_full_stack.py",
    "tests/web/test_browser.py",
    "tests/web/test_stop_process.py",
    "tests/companion/test_missions_flown.py",
    "tests/sim/test_geofence.py",
    "tests/gcs/test_cli.py",
    "tests/web/test_radio_upload.py",
    "tests/web/test_stream_rates.py",
    "tests/web/test_companion_log_fetch.py",
    "tests/companion/test_station_hold.py",
    "tests/companion/test_safety.py",
    "tests/web/test_link_loss_mission.py",
    "tests/web/test_stop_server.py",
    "tests/web/test_link_quality.py",
    "tests/stack/test_full_stack_radio.py",
    "tests/web/test_browser_ui.py",
    "tests/stack/test_launcher.py",
    "tests/sim/test_hostile_values.py",
    "tests/web/test_schemathesis.py",
    "tests/web/test_cli.py",
    "tests/stack/test_signing.py",
    "tests/gcs/test_hostile_vehicle.py",
    "tests/companion/test_engage.py",
    "tests/web/test_restart.py",
    "tests/web/test_credential_end.py",
    "tests/companion/test_identify_vehicle.py",
    "tests/web/test_fleet.py",
    "tests/web/test_browser_tlogs.py",
    "tests/web/test_api_vehicles.py",
    "tests/gcs/test_connection.py",
)


def pytest_configure(config: pytest.Config) -> None:
    """Let the processes the tests start see Ctrl-C as a terminal's user would.

    A suite started in the background by a non-interactive shell (``make test &``, ``nohup``, some CI runners)
    inherits SIGINT ignored, and an ignored signal stays ignored across ``exec``: Python then installs no
    KeyboardInterrupt handler, and a CLI the tests interrupt with SIGINT carries on, as it should when its user
    put it in the background. A handled signal is reset to the default at ``exec``, so handling it here gives
    every child the default back (each xdist worker runs this too)."""
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)


def pytest_collection_modifyitems(session: pytest.Session, config: pytest.Config, items: list[pytest.Item]) -> None:
    rank = {path: k for k, path in enumerate(SLOW_FILES)}
    items.sort(key=lambda item: rank.get(item.nodeid.split("::", 1)[0], len(rank)))  # stable: the rest keep order
