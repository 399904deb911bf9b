"""Which locked runtime dependencies install from a wheel on a Raspberry Pi OS companion (Linux aarch64, Python
3.11, glibc 2.36 on bookworm), read from uv.lock: the lock's wheel file names, their tags checked by ``packaging``.

``python -m tests.aarch64_lock`` prints one line per package (the README's "On a Raspberry Pi" section says the
result; tests/test_wheel.py keeps it true).
"""

from __future__ import annotations

import tomllib
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from packaging.markers import Marker
from packaging.tags import Tag, compatible_tags, cpython_tags
from packaging.utils import parse_wheel_filename

REPO = Path(__file__).resolve().parent.parent
PROJECT = "usv-mpc"
#: Raspberry Pi OS bookworm: Python 3.11.2, glibc 2.36, 64-bit ARM
PYTHON = (3, 11, 2)
GLIBC = (2, 36)
ENVIRONMENT = {"python_version": "3.11", "python_full_version": "3.11.2", "sys_platform": "linux",
               "platform_machine": "aarch64", "platform_system": "Linux", "os_name": "posix",
               "implementation_name": "cpython", "platform_python_implementation": "CPython", "extra": ""}  # fmt: skip


def _platforms() -> list[str]:
    tags = [f"manylinux_{GLIBC[0]}_{minor}_aarch64" for minor in range(GLIBC[1], 16, -1)]
    return [*tags, "manylinux2014_aarch64", "linux_aarch64"]


def pi_tags() -> set[Tag]:
    platforms = _platforms()
    return set(cpython_tags(PYTHON[:2], platforms=platforms)) | set(compatible_tags(PYTHON[:2], "cp311", platforms))


@dataclass(frozen=True)
class Found:
    name: str
    version: str
    wheel: str | None  # a wheel that installs on the Pi, or None
    sdist: bool  # the lock has a source archive (a build path: compilers and headers on the Pi)


def _applies(marker: str | None) -> bool:
    return marker is None or Marker(marker).evaluate(ENVIRONMENT)


def _version_for(packages: dict[str, list[dict[str, Any]]], name: str) -> dict[str, Any]:
    candidates = packages[name]
    if len(candidates) == 1:
        return candidates[0]
    for package in candidates:  # one version per Python range: the one whose resolution markers hold
        if any(_applies(m) for m in package.get("resolution-markers", [])):
            return package
    raise LookupError(f"no locked version of {name} for Python {'.'.join(map(str, PYTHON))}")


def runtime_closure(lock: dict[str, Any]) -> Iterator[dict[str, Any]]:
    """The locked packages ``pip install usv-mpc`` (no extras) pulls in on the Pi."""
    packages: dict[str, list[dict[str, Any]]] = {}
    for package in lock["package"]:
        packages.setdefault(package["name"], []).append(package)
    seen: set[str] = set()
    todo = [dep for dep in _version_for(packages, PROJECT).get("dependencies", []) if _applies(dep.get("marker"))]
    while todo:
        dep = todo.pop()
        if dep["name"] in seen:
            continue
        seen.add(dep["name"])
        package = _version_for(packages, dep["name"])
        yield package
        todo += [d for d in package.get("dependencies", []) if _applies(d.get("marker"))]


def check_lock(path: Path = REPO / "uv.lock") -> list[Found]:
    lock = tomllib.loads(path.read_text(encoding="utf-8"))
    tags = pi_tags()
    found = []
    for package in runtime_closure(lock):
        names = [w["url"].rsplit("/", 1)[1] for w in package.get("wheels", [])]
        fits = [n for n in names if parse_wheel_filename(n)[3] & tags]
        found.append(Found(package["name"], package["version"], fits[0] if fits else None, "sdist" in package))
    return sorted(found, key=lambda f: f.name)


if __name__ == "__main__":
    for f in check_lock():
        print(f"{f.name:24} {f.version:12} {f.wheel or ('NO WHEEL, sdist' if f.sdist else 'NO WHEEL, NO SDIST')}")
