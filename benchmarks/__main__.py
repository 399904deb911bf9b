"""Run every ``benchmarks/bench_*.py`` module's ``main()`` (or only the ones named on the command line)."""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys
from collections.abc import Sequence
from pathlib import Path

PREFIX = "bench_"


def discover() -> list[str]:
    """Names (without the prefix) of the benchmark modules in this package, sorted."""
    here = Path(__file__).parent
    return sorted(m.name[len(PREFIX) :] for m in pkgutil.iter_modules([str(here)]) if m.name.startswith(PREFIX))


def main(argv: Sequence[str] | None = None) -> int:
    available = discover()
    parser = argparse.ArgumentParser(prog="python -m benchmarks", description=__doc__)
    parser.add_argument("names", nargs="*", metavar="name", help=f"benchmarks to run (default all: {available})")
    args = parser.parse_args(argv)
    unknown = [n for n in args.names if n not in available]
    if unknown:
        parser.error(f"unknown benchmark(s) {unknown}; available: {available}")
    for name in args.names or available:
        print(f"== {PREFIX}{name} ==", flush=True)
        module = importlib.import_module(f"benchmarks.{PREFIX}{name}")
        module.main()
        print(flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
