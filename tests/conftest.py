"""Suite-wide collection order: which files start first.

``make test`` runs three workers with ``--dist loadfile`` (a file's tests share its module fixtures, often one
simulator) and ``--no-loadscope-reorder``, so the workers take files in collection order: the first three one each,
the next three queued behind them, then each file goes to the worker that needs one next. A file not named keeps its
place after the named ones. A stale list costs time, never correctness.

The order is measured (``--durations=0`` and each file's CPU, from a fresh-clone CI run on two cores):

* The ratio test's companions fly in real time at 8x and must not be starved, so it starts fourth, on the first
  worker after a file that waits on a slow radio, once lint, the type check and the manual (``make test`` runs them
  beside the suite) are done. Until it ends (about two minutes) the other two workers run files that mostly wait
  (radios, protocol timers) and no other companion-flying file.
* Then the files that use the most CPU and time, longest first, so that the short ones fill in around them at the
  end instead of one long file keeping a worker busy while the others idle.
"""

from __future__ import annotations

import signal

import pytest

#: the order (see above), from a fresh-clone run on two cores
SLOW_FILES = (
    # the first three workers' first files, then the ratio test on the first worker
    "tests/gcs/test_mission_system.py",
    "tests/web/test_radio_upload.py",
    "tests/web/test_stream_rates.py",
    "tests/companion/test_ratio.py",
    # files that mostly wait, beside the ratio test
    "tests/web/test_companion_log_fetch.py",
    "tests/sim/test_hostile_values.py",
    "tests/stack/test_full_stack_radio.py",
    "tests/gcs/test_hostile_vehicle.py",
    "tests/web/test_link_loss_mission.py",
    "tests/web/test_link_quality.py",
    "tests/web/test_credential_end.py",
    "tests/gcs/test_connection.py",
    # the rest, longest first
    "tests/web/test_stop_process.py",
    "tests/web/test_browser.py",
    "tests/stack/test_full_stack.py",
    "tests/companion/test_missions_flown.py",
    "tests/experiments/test_campaign.py",
    "tests/companion/test_safety.py",
    "tests/companion/test_station_hold.py",
    "tests/web/test_browser_ui.py",
    "tests/web/test_browser_fence.py",
    "tests/gcs/test_cli.py",
    "tests/web/test_api_vehicles.py",
    "tests/companion/test_identify_vehicle.py",
    "tests/web/test_api_missions.py",
    "tests/web/test_browser_tlogs.py",
    "tests/web/test_fleet.py",
    "tests/web/test_browser_mission.py",
    "tests/web/test_login_limits.py",
    "tests/web/test_schemathesis.py",
    "tests/web/test_api_users.py",
    "tests/web/test_limits.py",
    "tests/companion/test_engage.py",
    "tests/sim/test_mavproxy.py",
    "tests/stack/test_signing.py",
    "tests/companion/test_sensor_noise.py",
    "tests/stack/test_launcher.py",
    "tests/sim/test_geofence.py",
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
