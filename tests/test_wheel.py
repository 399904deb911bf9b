"""The wheel a companion computer installs: built from the tracked files alone, it carries the shore app's static
files and database migrations; every locked runtime dependency has a wheel for Raspberry Pi OS (aarch64, Python
3.11); and, where uv is at hand, the wheel installs with the locked versions into a fresh venv and runs from
outside the checkout."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from tests.aarch64_lock import check_lock
from tests.harness import REPO_ROOT

#: the tracked files the shore app opens at run time (web.app serves static/, web.db runs migrations/)
PACKAGE_DATA = ("web/static", "web/migrations", "sim/default.toml")


def _tracked(*paths: str) -> list[str]:
    out = subprocess.run(["git", "ls-files", "-z", *paths], cwd=REPO_ROOT, capture_output=True, check=True,
                         timeout=60).stdout.decode()  # fmt: skip
    return [p for p in out.split("\0") if p]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The wheel built by the project's PEP 517 backend from a copy of the tracked files (so nothing untracked or
    left in build/ can make it look complete)."""
    if shutil.which("git") is None or not (REPO_ROOT / ".git").exists():
        pytest.skip("not a git checkout: the tracked files are unknown")
    source = tmp_path_factory.mktemp("source")
    for name in _tracked():
        if (REPO_ROOT / name).is_file():
            (source / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(REPO_ROOT / name, source / name)
    out = tmp_path_factory.mktemp("dist")
    build = "from setuptools import build_meta; import sys; print(build_meta.build_wheel(sys.argv[1]))"
    result = subprocess.run([sys.executable, "-c", build, str(out)], cwd=source, capture_output=True, text=True,
                            timeout=300, check=False)  # fmt: skip
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    return out / result.stdout.strip().splitlines()[-1]


def test_the_wheel_carries_the_static_files_and_the_migrations(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    needed = [p for p in _tracked(*PACKAGE_DATA) if "__pycache__" not in p]
    assert any(p.startswith("web/static/vendor/") for p in needed) and any(p.startswith("web/migrations/versions/")
                                                                           for p in needed)  # fmt: skip
    missing = [p for p in needed if p not in names]
    assert missing == [], f"not in {wheel.name} (pyproject.toml [tool.setuptools.package-data]): {missing}"
    assert "stack/__main__.py" in names and "autopilot/companion/companion.py" in names
    assert {"experiments/__main__.py", "experiments/campaign/cli.py", "experiments/py.typed"} <= names


def test_every_locked_runtime_dependency_has_a_raspberry_pi_wheel():
    """README, "On a Raspberry Pi": no dependency builds from source on the companion."""
    found = check_lock()
    names = {f.name for f in found}
    assert {"numpy", "scipy", "osqp", "pymavlink", "pydantic-core"} <= names  # the closure was walked
    assert "pytest" not in names and "ray" not in names  # extras are not in it
    without = [f"{f.name} {f.version}" for f in found if f.wheel is None]
    assert without == [], f"no aarch64 / Python 3.11 wheel in uv.lock: {without}"


def _uv() -> str | None:
    local = REPO_ROOT / ".uv" / "bin" / "uv"
    return shutil.which("uv") or (str(local) if local.exists() else None)


def test_the_wheel_installs_with_the_locked_versions_and_runs_outside_the_checkout(wheel, tmp_path):
    uv = _uv()
    if uv is None:
        pytest.skip("uv is not installed (needed to install the lock offline from its cache)")
    venv = tmp_path / "venv"
    # the locked runtime set into a fresh venv, offline: uv sync reads the lock's file URLs and hashes, so the cache
    # that make's own sync filled is enough (a requirements file would need the index pages too)
    env = {**os.environ, "UV_PYTHON_DOWNLOADS": "never", "UV_OFFLINE": "1", "UV_PROJECT_ENVIRONMENT": str(venv)}
    sync = [uv, "sync", "--locked", "--no-install-project", "--no-dev", "--python", sys.executable]
    result = subprocess.run(sync, cwd=REPO_ROOT, env=env, capture_output=True, text=True, timeout=600, check=False)
    assert result.returncode == 0, result.stderr[-3000:]
    python = venv / "bin" / "python"
    result = subprocess.run([uv, "pip", "install", "--python", str(python), "--no-deps", str(wheel)], env=env,
                            capture_output=True, text=True, timeout=300, check=False)  # fmt: skip
    assert result.returncode == 0, result.stderr[-3000:]
    check = "import web.db, web.app, stack.service, importlib.resources as r; " \
            "print(r.files('web').joinpath('static/index.html').is_file(), web.db.MIGRATIONS.is_dir())"  # fmt: skip
    ran = subprocess.run([str(python), "-c", check], cwd=tmp_path, capture_output=True, text=True, timeout=120,
                         check=False, env={k: v for k, v in os.environ.items() if k != "PYTHONPATH"})  # fmt: skip
    assert ran.returncode == 0 and ran.stdout.split() == ["True", "True"], ran.stdout + ran.stderr
    helped = subprocess.run([str(python), "-m", "stack", "install-service", "--help"], cwd=tmp_path,
                            capture_output=True, text=True, timeout=120, check=False)  # fmt: skip
    assert helped.returncode == 0 and "install-service" in helped.stdout, helped.stdout + helped.stderr
    helped = subprocess.run([str(python), "-m", "experiments", "--help"], cwd=tmp_path, capture_output=True, text=True,
                            timeout=120, check=False)  # fmt: skip
    assert helped.returncode == 0 and "campaign" in helped.stdout and "paper" in helped.stdout, helped.stderr
