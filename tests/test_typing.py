"""The type-checking set-up stays whole: every package is checked and ships ``py.typed``, every ``type: ignore``
names its code and says why, and what ``gcs`` exports lazily is typed for a user's type checker."""

from __future__ import annotations

import ast
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from tests.harness import REPO_ROOT

PYPROJECT = tomllib.loads((REPO_ROOT / "pyproject.toml").read_text())


def _top_level_packages() -> list[str]:
    return sorted(p.parent.name for p in REPO_ROOT.glob("*/__init__.py") if not p.parent.name.startswith("."))


def test_every_top_level_package_is_type_checked():
    files = set(PYPROJECT["tool"]["mypy"]["files"])
    missing = [name for name in _top_level_packages() if name not in files]
    assert not missing, f"add {missing} to [tool.mypy] files in pyproject.toml"
    assert {"tests", "examples"} <= files


def test_every_shipped_package_has_py_typed():
    include = PYPROJECT["tool"]["setuptools"]["packages"]["find"]["include"]
    shipped = [name.rstrip("*") for name in include]
    assert "py.typed" in PYPROJECT["tool"]["setuptools"]["package-data"]["*"]
    missing = [name for name in shipped if not (REPO_ROOT / name / "py.typed").is_file()]
    assert not missing, f"packages without py.typed: {missing}"


_IGNORE = re.compile(r"#\s*type:\s*ignore(?P<rest>.*)$")
_WITH_CODE_AND_REASON = re.compile(r"^\[[a-z-]+(, *[a-z-]+)*\]\s+#\s*\S")


def _python_files() -> list[Path]:
    roots = PYPROJECT["tool"]["mypy"]["files"]
    return sorted(f for root in roots for f in (REPO_ROOT / root).rglob("*.py"))


def test_every_type_ignore_names_its_code_and_says_why():
    bad = []
    for path in _python_files():
        for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            match = _IGNORE.search(line)
            if match and not _WITH_CODE_AND_REASON.match(match.group("rest")):
                bad.append(f"{path.relative_to(REPO_ROOT)}:{number}: {line.strip()}")
    assert not bad, "each needs '# type: ignore[code]  # why':\n" + "\n".join(bad)


def _type_checking_imports(module_path: Path) -> dict[str, str]:
    """name -> module of the ``from M import N as N`` lines under ``if TYPE_CHECKING:``."""
    tree = ast.parse(module_path.read_text(encoding="utf-8"))
    names: dict[str, str] = {}
    for node in tree.body:
        if isinstance(node, ast.If) and isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING":
            for stmt in node.body:
                assert isinstance(stmt, ast.ImportFrom) and stmt.module is not None
                for alias in stmt.names:
                    assert alias.asname == alias.name, f"{alias.name}: re-export it as itself"
                    names[alias.name] = stmt.module
    return names


def test_gcs_lazy_names_are_visible_to_type_checkers():
    """``gcs.__getattr__`` loads the public names on first use; without the TYPE_CHECKING imports a type checker
    saw each as ``object`` (``Vehicle.wait(conn)``: "object" has no attribute "wait")."""
    import gcs
    import gcs.errors

    expected = dict(gcs._LAZY)
    expected.update({name: "gcs.errors" for name in gcs.errors.__all__ if name[0].isupper()})
    assert _type_checking_imports(REPO_ROOT / "gcs" / "__init__.py") == expected


USER_SCRIPT = """\
from gcs import Connection, GcsError, Vehicle, load_mission

def upload(url: str, path: str) -> int:
    try:
        with Connection(url) as conn:
            boat = Vehicle.wait(conn, timeout_s=5.0)
            report = boat.missions.upload(load_mission(path).items)
            return report.items + boat.system_id
    except GcsError as exc:
        return len(str(exc))

reveal_type(Vehicle.wait)
"""


def test_a_users_script_type_checks_against_gcs(tmp_path):
    pytest.importorskip("mypy")
    script = tmp_path / "user_script.py"
    script.write_text(USER_SCRIPT)
    done = subprocess.run(
        [sys.executable, "-m", "mypy", "--config-file", "", "--ignore-missing-imports", "--strict",
         "--cache-dir", str(tmp_path / "cache"), "--follow-imports", "silent", str(script)],
        cwd=REPO_ROOT, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert "-> gcs.vehicle.Vehicle" in done.stdout, done.stdout + done.stderr
    assert done.returncode == 0, done.stdout + done.stderr
