"""The reference manual reads the docstrings as numpy style (mkdocs.yml). ``mkdocs build --strict`` (in ``make
test``) fails on what mkdocstrings warns about; this test catches what it silently renders wrong: a Parameters or
Attributes entry written ``name : description`` on one line (numpy reads the description as the type and leaves the
description empty) or ``name: description``."""

from __future__ import annotations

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
