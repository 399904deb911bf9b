"""The command-line tools answer ``--help`` and report a bad file without importing what only some commands need
(scipy.signal / scipy.optimize for identification, OSQP and matplotlib for the paper study, pymavlink's mavutil and
numpy for a link, mavsdk; for ``python -m sim``: numpy, pymavlink's dialect and the simulator itself): checked on the
import graph, in a fresh interpreter, not by timing (that is in ``benchmarks/bench_cli_startup.py``)."""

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


def modules_of_command(argv: list[str]) -> set[str]:
    """The modules ``python ARGV`` imports, as typed (``-m sim --help``), from ``-X importtime``'s report."""
    out = subprocess.run([sys.executable, "-X", "importtime", *argv], cwd=REPO_ROOT, capture_output=True, text=True,
                         timeout=120, check=False)  # fmt: skip
    rows = [line.rpartition("|")[2].strip() for line in out.stderr.splitlines() if line.startswith("import time:")]
    if len(rows) < 10 or "encodings" not in rows:
        raise AssertionError(f"no import report from python {' '.join(argv)}: {out.stderr[-2000:]}")
    return set(rows)


HEAVY = {"scipy.signal", "scipy.optimize", "osqp", "matplotlib", "mavsdk"}
#: what a run of the simulator needs and its --help must not load
SIM_RUN = {"numpy", "pymavlink", "pymavlink.dialects.v20.ardupilotmega", "sim.world", "sim.flight_controller"}


@pytest.mark.parametrize(
    ("module", "entry", "argv", "also_absent"),
    [
        ("autopilot.__main__", "main", ["--help"], {"numpy", "pymavlink"}),
        ("autopilot.__main__", "main", ["identify", "/no/such/log.csv"], {"pymavlink"}),
        ("autopilot.__main__", "main", ["paper", "--help"], set()),
        ("experiments.__main__", "main", ["--help"], {"numpy", "pymavlink"}),
        ("experiments.__main__", "main", ["paper", "--help"], set()),
        ("gcs.cli", "main", ["--help"], {"pymavlink", "numpy"}),
        ("gcs.cli", "main", ["upload", "--help"], {"pymavlink.mavutil", "numpy"}),
        ("gcs.cli", "main", ["upload", "/no/such/mission.waypoints"], {"pymavlink.mavutil", "numpy"}),
        ("gcs.cli", "main", ["plan", "survey", "--help"], {"pymavlink.mavutil", "numpy", "shapely"}),
    ],
)
def test_help_and_a_bad_file_import_only_what_they_need(module, entry, argv, also_absent):
    loaded = modules_after(module, entry, argv)
    assert not (HEAVY | also_absent) & loaded, sorted((HEAVY | also_absent) & loaded)


@pytest.mark.parametrize(
    "argv",
    [
        ["-m", "sim", "--help"],
        ["-m", "sim", "--link", "nonsense"],  # a bad flag is reported before the simulator is loaded
        ["-m", "sim", "--speedup", "-1"],
    ],
)
def test_the_simulators_help_and_bad_flags_load_no_simulator(argv):
    loaded = modules_of_command(argv)
    assert "sim.__main__" in loaded or "sim.cli_defaults" in loaded, sorted(loaded)  # it ran the simulator's CLI
    assert not (HEAVY | SIM_RUN) & loaded, sorted((HEAVY | SIM_RUN) & loaded)


#: a MAVLink dialect, a solver, a web or database framework, a cluster: what no --help needs
STARTUP_HEAVY = HEAVY | {"numpy", "scipy", "pymavlink.dialects.v20.ardupilotmega", "pydantic", "fastapi",
                         "sqlalchemy", "ray", "pyarrow"}  # fmt: skip


@pytest.mark.parametrize(
    ("argv", "needed"),
    [
        (["-m", "web", "--help"], set()),
        (["-m", "web", "--port", "nonsense"], set()),
        (["-m", "stack", "--help"], set()),
        (["-m", "benchmarks", "--help"], set()),
        (["-m", "experiments", "--help"], set()),
        # a bad file needs its reader, and no more: the settings' pydantic, the config's numpy, the campaign's spec
        (["-m", "web", "--config", "{bad}"], {"pydantic"}),
        (["-m", "stack", "up", "--config", "{bad}"], set()),
        (["-m", "autopilot", "run", "--fc", "udpout:127.0.0.1:9", "--config", "{bad}"], {"numpy"}),
        (["-m", "experiments", "campaign", "{bad}", "--out", "{out}"],
         {"numpy", "pymavlink.dialects.v20.ardupilotmega"}),
    ],
)
def test_each_cli_answers_help_and_a_bad_file_without_what_it_does_not_need(argv, needed, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("not_a_key_anywhere = 1\n")
    argv = [a.format(bad=bad, out=tmp_path / "out") for a in argv]
    loaded = modules_of_command(argv)
    assert argv[1] in loaded, sorted(loaded)  # it ran that CLI (python -m runs its __main__ as __main__)
    assert not (STARTUP_HEAVY - needed) & loaded, sorted((STARTUP_HEAVY - needed) & loaded)


def test_the_import_report_sees_what_a_run_loads():
    """The guard above can fail: the simulator's world, imported as a run imports it, shows up with all of SIM_RUN."""
    loaded = modules_of_command(["-c", "import sim.flight_controller, sim.world"])
    assert loaded >= SIM_RUN, sorted(SIM_RUN - loaded)
