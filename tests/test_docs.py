"""The reference manual reads the docstrings as numpy style (mkdocs.yml). ``mkdocs build --strict`` (in ``make
test``) fails on what mkdocstrings warns about; this test catches what it silently renders wrong: a Parameters or
Attributes entry written ``name : description`` on one line (numpy reads the description as the type and leaves the
description empty) or ``name: description``. It also checks that every page and section of the manual that code,
tests or the README cite (``docs/design/paper.md#units-of-k``) exists."""

from __future__ import annotations

import os
import re
from pathlib import Path

import pytest

from tests.harness import REPO_ROOT

pytest.importorskip("griffe", reason="the docs extra (pip install '.[docs]') brings griffe")
import griffe  # noqa: E402  (after the skip: without the docs extra the module is skipped, not an error)

PACKAGES = sorted(p.parent.name for p in REPO_ROOT.glob("*/__init__.py") if p.parent.name not in {"tests"})
SECTIONS = {"parameters", "attributes", "other parameters"}


def _misparsed(obj: griffe.Object, found: list[str]) -> None:
    if obj.docstring is not None:
        for section in griffe.parse_numpy(obj.docstring):
            if section.kind.value not in SECTIONS:
                continue
            for entry in section.value:
                if not (entry.description or "").strip() or " " in entry.name or ":" in entry.name:
                    found.append(f"{obj.path} (line {obj.docstring.lineno}): {section.kind.value} {entry.name!r}")
    for member in obj.members.values():
        if isinstance(member, griffe.Object):  # not an Alias (an imported name)
            _misparsed(member, found)


@pytest.mark.parametrize("package", [p for p in PACKAGES if p not in {"benchmarks", "examples"}])
def test_numpy_sections_parse_into_name_and_description(package):
    found: list[str] = []
    _misparsed(griffe.load(package, search_paths=[str(REPO_ROOT)], docstring_parser="numpy"), found)
    assert not found, "write each entry as 'name' then its description indented below:\n" + "\n".join(found)


def test_every_api_page_documents_a_package():
    pages = sorted((REPO_ROOT / "docs" / "api").glob("*.md"))
    assert pages
    for page in pages:
        assert f"::: {page.stem}" in page.read_text(), f"{page.name} should render ::: {page.stem}"


# --- citations of the manual's pages ("docs/design/paper.md#units-of-k") from code, tests and the README ---------

_SKIP_DIRS = {".git", ".venv", ".uv", "out", "node_modules", "__pycache__", ".mypy_cache", ".ruff_cache",
              ".pytest_cache", "usv_mpc.egg-info"}  # fmt: skip
_CITATION = re.compile(r"(?<![\w/.])docs/[\w./-]+\.md(?:#[\w-]+)?")
_FENCE = re.compile(r"^\s*(```|~~~)")


def _cited_from() -> list[Path]:
    found = []
    for root, dirs, files in os.walk(REPO_ROOT):
        dirs[:] = [d for d in dirs if d not in _SKIP_DIRS and not d.startswith(".")]  # .venv-latest, .venv-lowest...
        found += [Path(root, f) for f in files if f.endswith((".py", ".md", ".toml", ".yml"))]
    return sorted(found)


def _anchors(page: Path) -> set[str]:
    """The heading ids mkdocs gives ``page`` (Python-Markdown's toc slugify; headings outside code fences)."""
    from markdown.extensions.toc import slugify  # mkdocs' own dependency, in the docs extra

    anchors, fenced = set(), False
    for line in page.read_text().splitlines():
        if _FENCE.match(line):
            fenced = not fenced
        elif not fenced and (heading := re.match(r"#{1,6}\s+(.+?)\s*#*\s*$", line)):
            anchors.add(slugify(re.sub(r"[`*_]{1,2}(?=\S)|(?<=\S)[`*_]{1,2}", "", heading[1]), "-"))
    return anchors


def test_every_cited_manual_page_and_section_exists():
    broken, cited = [], 0
    for path in _cited_from():
        for number, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
            for citation in _CITATION.findall(line):
                cited += 1
                page, _, anchor = citation.partition("#")
                where = f"{path.relative_to(REPO_ROOT)}:{number}: {citation}"
                if not (REPO_ROOT / page).is_file():
                    broken.append(f"{where} (no such page)")
                elif anchor and anchor not in _anchors(REPO_ROOT / page):
                    broken.append(f"{where} (no such section; the page has {sorted(_anchors(REPO_ROOT / page))})")
    assert cited, "no citations found: the scan is broken"
    assert not broken, "citations of pages or sections that do not exist:\n" + "\n".join(broken)


def test_no_comment_cites_the_design_notes_outside_the_repository():
    # the design notes the code relies on are docs/design/; ../shared/DESIGN.md is not part of a checkout
    found = [f"{path.relative_to(REPO_ROOT)}:{number}"
             for path in _cited_from() if (path.suffix == ".py" or path.name == "README.md") and path != Path(__file__)
             for number, line in enumerate(path.read_text(errors="replace").splitlines(), 1)
             if "DESIGN.md" in line]  # fmt: skip
    assert not found, "cite docs/design/ instead of DESIGN.md at: " + ", ".join(found)
