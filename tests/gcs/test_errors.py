"""gcs.errors is the one exception family: the tree drawn in its docstring is the real hierarchy, no gcs module
defines an exception elsewhere, and the old import paths still give the same classes."""

from __future__ import annotations

import importlib
import inspect
import pkgutil
import re

import pytest

import gcs
import gcs.errors as errors


def _drawn_tree() -> dict[str, str]:
    """{class name: parent name} read from the box drawing in gcs.errors' docstring."""
    parents: dict[str, str] = {}
    stack: list[tuple[int, str]] = []  # (depth, name)
    for line in errors.__doc__.splitlines():
        match = re.match(r"^(\s*(?:[│ ]   )*)(?:[├└]── )?([A-Z]\w+)\b", line)
        if not match or not line.strip() or not re.search(r"[├└]── |^\s{4}GcsError", line):
            continue
        depth = len(match.group(1)) // 4 + (1 if "── " in line else 0)
        name = match.group(2)
        while stack and stack[-1][0] >= depth:
            stack.pop()
        if stack:
            parents[name] = stack[-1][1]
        stack.append((depth, name))
    return parents


def test_docstring_tree_is_the_class_hierarchy():
    drawn = _drawn_tree()
    defined = {
        name: cls for name, cls in vars(errors).items() if inspect.isclass(cls) and issubclass(cls, errors.GcsError)
    }
    assert set(drawn) == set(defined) - {"GcsError"}
    for name, parent in drawn.items():
        assert getattr(errors, parent) in defined[name].__bases__, f"{name} is drawn under {parent}"
    assert set(defined) <= set(errors.__all__)


def test_no_gcs_module_defines_its_own_exception():
    strays = []
    for info in pkgutil.walk_packages(gcs.__path__, "gcs."):
        if info.name.endswith("__main__") or info.name == "gcs.errors":
            continue
        module = importlib.import_module(info.name)
        for name, obj in vars(module).items():
            if inspect.isclass(obj) and issubclass(obj, BaseException) and obj.__module__ == info.name:
                strays.append(f"{info.name}.{name}")
    assert strays == []


def test_signing_key_error_is_a_value_error():
    assert issubclass(errors.SigningKeyError, ValueError)  # callers that caught ValueError before still do


def test_public_names_of_the_package():
    """The names the web app and scripts import from ``gcs`` (httpx's test_exported_members): each resolves to the
    object of its capability module, and every exception of the family is among them."""
    for name in gcs.__all__:
        obj = getattr(gcs, name)
        assert getattr(obj, "__name__", name) == name
    assert {n for n in errors.__all__ if n[0].isupper()} <= set(gcs.__all__)
    wanted = {"Connection", "Vehicle", "VehicleState", "StateTracker", "MissionClient", "EmergencyStop", "ParamClient"}
    assert wanted <= set(gcs.__all__)
    assert gcs.Vehicle is importlib.import_module("gcs.vehicle").Vehicle
    with pytest.raises(AttributeError, match="module 'gcs' has no attribute 'Nope'"):
        _ = gcs.Nope
