"""Which installed packages differ from the lock: ``make test-latest``'s answer to "what moved?".

Usage: ``python tools/lock_drift.py LOCKED.txt INSTALLED.txt``, where LOCKED is ``uv export --no-hashes`` output
(``name==version ; markers`` lines, a package may appear once per marker set) and INSTALLED is ``uv pip freeze``.
Prints one line per package whose installed version is none of its locked ones, or that the lock does not have;
always exits 0 (it informs, the tests after it judge).
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

_PIN = re.compile(r"^([A-Za-z0-9][A-Za-z0-9._-]*)==([^\s;]+)")


def canonical(name: str) -> str:
    """PEP 503 normalised name (``Foo_Bar`` and ``foo-bar`` are one package)."""
    return re.sub(r"[-_.]+", "-", name).lower()


def pins(text: str) -> dict[str, set[str]]:
    """``name -> versions`` of every ``name==version`` line (comments, ``-e`` lines and options are skipped)."""
    found: dict[str, set[str]] = {}
    for line in text.splitlines():
        match = _PIN.match(line.strip())
        if match:
            found.setdefault(canonical(match[1]), set()).add(match[2])
    return found


def drift(locked: dict[str, set[str]], installed: dict[str, set[str]]) -> list[str]:
    """One line per installed package whose version is not locked, sorted by name."""
    lines = []
    for name in sorted(installed):
        version = ", ".join(sorted(installed[name]))
        if name not in locked:
            lines.append(f"  {name} {version} (not in the lock)")
        elif not installed[name] & locked[name]:
            lines.append(f"  {name} {' / '.join(sorted(locked[name]))} -> {version}")
    return lines


def main(argv: list[str]) -> int:
    if len(argv) != 2:
        print(__doc__.strip().splitlines()[2], file=sys.stderr)
        return 2
    locked, installed = (pins(Path(p).read_text(encoding="utf-8")) for p in argv)
    moved = drift(locked, installed)
    print(f"lock drift: {len(moved)} package(s) differ from uv.lock" + (":" if moved else ""))
    for line in moved:
        print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
