"""``python -m experiments campaign SPEC.toml --out DIR [--address HOST:PORT] [--fidelity in-process|sitl]``.

Runs every run of the campaign file on Ray (all local cores by default, or the cluster at ``--address``), or in
this process with ``--serial``; started again with the same ``--out`` it resumes. Prints a progress bar on stderr
and, at the end, where the results are. Exit status: 0 when every run finished (failed runs are recorded in the
results, and counted on the last line), 2 for a bad command line, spec or output directory, a missing Ray, or a
cluster that refused this machine's Ray token (the message says where the token goes), 130 when interrupted
(finished runs are kept: run the same command to continue). ``python -m sim campaign`` is an alias, kept for one
release.
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import NoReturn

from experiments.campaign.controllers import FIDELITIES
from experiments.campaign.driver import RayUnavailable, run_campaign
from experiments.campaign.results import FORMATS, OutputError
from experiments.campaign.spec import SpecError, load_spec

PROG = "python -m experiments campaign"
EXIT_USAGE = 2
EXIT_INTERRUPTED = 130


class _UsageError(Exception):
    pass


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # one line, exit 2
        raise _UsageError(message)


def _address(text: str) -> str:
    host, sep, port = text.rpartition(":")
    if text == "auto":
        return text
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise argparse.ArgumentTypeError(f"--address {text!r}: expected HOST:PORT of a Ray head node, or auto")
    return text


def _cpus(text: str) -> int:
    if not text.isdigit() or int(text) < 1:
        raise argparse.ArgumentTypeError(f"--num-cpus {text!r}: expected a whole number >= 1")
    return int(text)


def build_parser(prog: str = PROG) -> argparse.ArgumentParser:
    p = _Parser(prog=prog, description=__doc__.split("\n\n")[0].strip("`. "))
    p.add_argument("spec", type=Path, help="campaign file (TOML), e.g. examples/campaigns/sea_sweep.toml")
    p.add_argument("--out", type=Path, required=True, help="output directory (created; resumed if it holds this run)")
    p.add_argument("--address", type=_address, default=None, help="join the Ray cluster at HOST:PORT")
    p.add_argument("--fidelity", choices=FIDELITIES, default="in-process",
                   help="in-process closed loop (default) or the simulator as a process over MAVLink")  # fmt: skip
    p.add_argument("--serial", action="store_true", help="run in this process, without Ray")
    p.add_argument("--num-cpus", type=_cpus, default=None, help="local Ray: CPUs to use (default: all)")
    p.add_argument("--format", choices=FORMATS, default=None, help="results file (default parquet if pyarrow is "
                   "installed, else csv)")  # fmt: skip
    p.add_argument("--no-plots", action="store_true", help="skip the plots")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def _default_format() -> str:
    # found, not imported: importing pyarrow costs start-up, and the results writer imports it when it writes
    return "parquet" if importlib.util.find_spec("pyarrow") is not None else "csv"


def main(argv: Sequence[str] | None = None, *, prog: str = PROG) -> int:
    """Run the campaign command; ``prog`` names it in usage and error lines (the ``usv-sim campaign`` alias
    keeps its own)."""
    try:
        args = build_parser(prog).parse_args(argv)
        if args.serial and (args.address or args.num_cpus):
            raise _UsageError("--serial runs without Ray: it does not go with --address or --num-cpus")
        fmt = args.format or _default_format()
        if fmt == "parquet" and _default_format() != "parquet":
            raise _UsageError("--format parquet needs pyarrow: pip install 'usv-mpc[campaign]', or --format csv")
        spec = load_spec(args.spec, args.fidelity)
        report = run_campaign(spec, args.out, use_ray=not args.serial, address=args.address, num_cpus=args.num_cpus,
                              fmt=fmt, plots=not args.no_plots,
                              progress=None if args.quiet else sys.stderr)  # fmt: skip
    except (_UsageError, SpecError, OutputError, RayUnavailable) as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr, flush=True)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print(f"{prog}: interrupted; finished runs are kept in {args.out}: run the same command to continue",
              file=sys.stderr, flush=True)  # fmt: skip
        return EXIT_INTERRUPTED
    print(f"{prog}: {report.total} runs ({report.skipped} already done, {report.ran} run now, {report.failed} "
          f"failed) in {report.wall_s:.1f} s (+{report.startup_s:.1f} s starting Ray) on {len(report.nodes)} node(s); "
          f"results: "
          f"{', '.join(str(f) for f in report.files)}", flush=True)  # fmt: skip
    return 0
