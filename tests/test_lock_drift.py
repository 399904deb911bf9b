"""``tools/lock_drift.py``: the packages ``make test-latest`` installed that differ from the lock."""

from __future__ import annotations

import subprocess
import sys

from tests.harness import REPO_ROOT
from tools.lock_drift import drift, pins

LOCKED = """\
# header comment
-e .
numpy==2.4.6 ; python_full_version >= '3.11'
scipy==1.17.1 ; python_full_version < '3.12'
scipy==1.18.1 ; python_full_version >= '3.12'
Typing_Extensions==4.16.0
"""


def test_pins_read_uv_export_lines_with_markers_and_normalised_names():
    assert pins(LOCKED) == {"numpy": {"2.4.6"}, "scipy": {"1.17.1", "1.18.1"}, "typing-extensions": {"4.16.0"}}


def test_drift_names_each_moved_and_each_unlocked_package_only():
    installed = pins("numpy==2.5.0\nscipy==1.17.1\ntyping_extensions==4.16.0\nnewpkg==1.0\n")
    assert drift(pins(LOCKED), installed) == ["  newpkg 1.0 (not in the lock)", "  numpy 2.4.6 -> 2.5.0"]
    assert drift(pins(LOCKED), pins(LOCKED)) == []


def test_the_script_prints_the_count_and_the_lines(tmp_path):
    (tmp_path / "locked.txt").write_text(LOCKED)
    (tmp_path / "installed.txt").write_text("numpy==2.5.0\n")
    done = subprocess.run([sys.executable, str(REPO_ROOT / "tools" / "lock_drift.py"), str(tmp_path / "locked.txt"),
                           str(tmp_path / "installed.txt")], capture_output=True, text=True, timeout=60)  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines() == ["lock drift: 1 package(s) differ from uv.lock:", "  numpy 2.4.6 -> 2.5.0"]
