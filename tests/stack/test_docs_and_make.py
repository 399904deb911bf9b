"""The README's picture is what its script draws, and ``make run`` installs only the stack and runs the launcher."""

from __future__ import annotations

import importlib.util
import os
import re
import subprocess
import sys
import xml.etree.ElementTree as ET

import pytest

from tests.harness import REPO_ROOT


def test_architecture_svg_is_the_scripts_drawing_and_well_formed():
    spec = importlib.util.spec_from_file_location("architecture", REPO_ROOT / "docs" / "architecture.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up
    try:
        spec.loader.exec_module(module)
    finally:
        del sys.modules[spec.name]
    drawn = module.draw()
    assert (REPO_ROOT / "docs" / "architecture.svg").read_text(encoding="utf-8") == drawn, (
        "docs/architecture.svg is stale: run python docs/architecture.py")
    root = ET.fromstring(drawn)
    texts = " ".join(t.text or "" for t in root.iter("{http://www.w3.org/2000/svg}text"))
    for part in ("shore app", "flight controller", "companion", "browser", "EMERGENCY STOP"):
        assert part in texts


def make_dry_run(target: str, tmp_path) -> list[str]:
    # --no-print-directory: under `make test` (MAKELEVEL > 0) make would add "Entering/Leaving directory" lines
    done = subprocess.run(["make", "--no-print-directory", "-n", target, f"VENV={tmp_path / 'venv'}"],
                          cwd=REPO_ROOT, capture_output=True, text=True, timeout=60, check=True)  # fmt: skip
    return done.stdout.splitlines()


def test_make_run_installs_only_the_stack_from_the_lock_and_starts_the_launcher(tmp_path):
    run = make_dry_run("run", tmp_path)
    installs = [line for line in run if " sync " in line or " install " in line and "uv==" not in line]
    assert installs == [".uv/bin/uv sync --locked --inexact --python python3"], run
    assert run[-1].strip() == f"{tmp_path / 'venv'}/bin/python -m stack"
    test = make_dry_run("test", tmp_path)
    syncs = [line for line in test if " sync " in line]
    assert syncs == [".uv/bin/uv sync --locked --python python3 --extra test --extra bench --extra docs"], test
    assert test[-1].endswith("-m pytest -n 3 --dist loadfile --no-loadscope-reorder")


def test_uv_is_pinned_in_one_place_and_the_lock_matches_pyproject():
    makefile = (REPO_ROOT / "Makefile").read_text(encoding="utf-8")
    pinned = re.search(r"^UV_VERSION := (\S+)$", makefile, re.M)
    assert pinned, "Makefile: UV_VERSION"
    uv = REPO_ROOT / ".uv" / "bin" / "uv"
    if not uv.exists():  # make created it for this run; a bare pytest without make has none
        pytest.skip(".uv/bin/uv missing (make test installs it)")
    version = subprocess.run([str(uv), "--version"], capture_output=True, text=True, timeout=30, check=True)
    assert version.stdout.split()[1] == pinned[1]
    # --locked fails when pyproject.toml changed without a re-lock; nothing is written
    check = subprocess.run([str(uv), "lock", "--check", "--offline"], cwd=REPO_ROOT, capture_output=True, text=True,
                           timeout=120, env={**os.environ, "UV_PYTHON_DOWNLOADS": "never"})  # fmt: skip
    assert check.returncode == 0, check.stderr
