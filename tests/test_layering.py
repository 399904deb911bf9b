"""The layers, read from the imports (issue 23): a change that makes a lower layer import a higher one fails here.

::

    usvcore                       the shared vocabulary: imports none of ours
    gcs, the control core, sim    each on usvcore only (the control core: autopilot/ outside companion/)
    autopilot.companion           on usvcore, gcs and the control core
    web                           on usvcore and gcs
    stack, experiments, benchmarks, examples, tools, tests: on top

Entry points (``__main__`` modules) may dispatch to a layer above: ``python -m autopilot run`` starts the
companion, ``python -m sim campaign`` and ``python -m autopilot paper`` run the experiments.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from tests.harness import REPO_ROOT

OURS = ("usvcore", "gcs", "autopilot", "companion", "sim", "web", "stack", "experiments", "benchmarks", "examples",
        "tools", "tests")  # fmt: skip
ALLOWED: dict[str, set[str]] = {
    "usvcore": set(),
    "gcs": {"usvcore"},
    "autopilot": {"usvcore"},
    "sim": {"usvcore"},
    "companion": {"usvcore", "gcs", "autopilot"},
    "web": {"usvcore", "gcs"},
}
#: entry points and what they may dispatch to beyond their layer
ENTRY_POINTS: dict[str, set[str]] = {
    "autopilot/__main__.py": {"companion", "experiments", "gcs"},
    "sim/__main__.py": {"experiments"},
}


def _layer(module: str) -> str | None:
    """The layer of a dotted module name (``autopilot.companion.x`` is the companion, not the control core)."""
    parts = module.split(".")
    if parts[0] == "autopilot" and len(parts) > 1 and parts[1] == "companion":
        return "companion"
    return parts[0] if parts[0] in OURS else None


def _imports(path: Path) -> set[str]:
    """Every module of ours that ``path`` imports, at the top or inside a function (a lazy import is still one)."""
    package = ".".join(path.relative_to(REPO_ROOT).with_suffix("").parts[:-1])
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative: resolve against this module's package
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                found.add(".".join([*base, node.module] if node.module else base))
            elif node.module:
                found.add(node.module)
    return {m for m in found if _layer(m) is not None}


def _modules(layer: str) -> list[Path]:
    if layer == "companion":
        return sorted((REPO_ROOT / "autopilot" / "companion").rglob("*.py"))
    paths = sorted((REPO_ROOT / layer).rglob("*.py"))
    if layer == "autopilot":
        paths = [p for p in paths if "companion" not in p.relative_to(REPO_ROOT).parts]
    return paths


@pytest.mark.parametrize("layer", sorted(ALLOWED))
def test_each_layer_imports_only_the_layers_below_it(layer):
    wrong = []
    for path in _modules(layer):
        name = path.relative_to(REPO_ROOT).as_posix()
        allowed = ALLOWED[layer] | {layer} | ENTRY_POINTS.get(name, set())
        wrong += [f"{name} imports {m}" for m in sorted(_imports(path)) if _layer(m) not in allowed]
    assert _modules(layer), f"no modules found for {layer}"
    assert wrong == [], "\n".join(wrong)


def test_the_reader_sees_a_violation():
    """The check itself: a module of the simulator importing the controller is caught, a lazy import too."""
    tree = "def f():\n    from autopilot.path import segment_errors\n"
    path = REPO_ROOT / "sim" / "_layering_probe.py"
    try:
        path.write_text(tree, encoding="utf-8")
        assert _imports(path) == {"autopilot.path"}
    finally:
        path.unlink(missing_ok=True)
