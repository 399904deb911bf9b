"""The command-line tools answer ``--help`` and report a bad file without importing what only some commands need
(scipy.signal / scipy.optimize for identification, OSQP and matplotlib for the paper study, pymavlink's mavutil and
numpy for a link, mavsdk): checked on the import graph, in a fresh interpreter, not by timing (that is in
``benchmarks/bench_cli_startup.py``)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from tests.harness import REPO_ROOT

PROBE = """
import contextlib, io, json, sys
from {module} import {entry}
with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
    try:
        {entry}({argv!r})
    except SystemExit:
        pass
print(json.dumps(sorted(sys.modules)))
"""


def modules_after(module: str, entry: str, argv: list[str]) -> set[str]:
    code = PROBE.format(module=module, entry=entry, argv=argv)
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO_ROOT, capture_output=True, text=True, timeout=120,
                         check=True)  # fmt: skip
    return set(json.loads(out.stdout.splitlines()[-1]))


HEAVY = {"scipy.signal", "scipy.optimize", "osqp", "matplotlib", "mavsdk"}


@pytest.mark.parametrize(
    ("module", "entry", "argv", "also_absent"),
    [
        ("autopilot.__main__", "main", ["--help"], set()),
        ("autopilot.__main__", "main", ["paper", "--help"], set()),
        ("gcs.cli", "main", ["--help"], {"pymavlink.mavutil", "numpy"}),
        ("gcs.cli", "main", ["upload", "--help"], {"pymavlink.mavutil", "numpy"}),
        ("gcs.cli", "main", ["upload", "/no/such/mission.waypoints"], {"pymavlink.mavutil", "numpy"}),
        ("gcs.cli", "main", ["plan", "survey", "--help"], {"pymavlink.mavutil", "numpy", "shapely"}),
    ],
)
def test_help_and_a_bad_file_import_only_what_they_need(module, entry, argv, also_absent):
    loaded = modules_after(module, entry, argv)
    assert not (HEAVY | also_absent) & loaded, sorted((HEAVY | also_absent) & loaded)
