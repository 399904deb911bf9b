"""Command line for K/T identification: identify a boat from a maneuver log, or simulate one.

    python -m autopilot.identify_cli identify zigzag.csv [--method fit|paper|turning-circle] [--turning turn.csv]
    python -m autopilot.identify_cli maneuver zigzag --K 0.42 --T 0.41 --out zigzag.csv [--noise-deg 0.5]

Logs are CSV with the columns ``time_s, heading_deg, rudder_deg`` and optionally ``yaw_rate_deg_s``
(:func:`autopilot.identification.load_csv`). :func:`add_commands` registers the same two commands on another
argparse parser (``python -m autopilot``). Exit status: 0 identified, 1 the data cannot identify the model,
2 bad arguments or an unreadable file.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from typing import TYPE_CHECKING

# numpy and scipy (the fit, the simulation) are imported by the command that runs, so that --help and a bad
# argument answer at once (benchmarks/bench_cli_startup.py)
if TYPE_CHECKING:
    from autopilot.identification import IdentificationResult

#: --method's names -> the member of ``autopilot.identification.Method`` they select
METHODS = {"fit": "OUTPUT_ERROR_FIT", "paper": "PAPER", "turning-circle": "TURNING_CIRCLE"}
#: a simulated log longer than this is refused (about 30 MB of CSV): a typo in --duration or --dt, not a test
MAX_MANEUVER_SAMPLES = 1_000_000


def format_result(result: IdentificationResult) -> str:
    """A few lines a person reads: the estimate with its standard error, the residual, the warnings."""
    lines = [
        f"method      {result.method.value}",
        f"K           {result.K:.5g} 1/s  (std {result.K_std:.2g})",
        f"T           {result.T:.5g} s  (std {result.T_std:.2g})",
        f"rms heading {math.degrees(result.rms_residual_rad):.3f} deg over {result.n_samples} samples",
    ]
    if result.rudder_bias_rad:
        lines.append(f"rudder bias {math.degrees(result.rudder_bias_rad):.3f} deg")
    lines.extend(f"warning     {w}" for w in result.warnings)
    return "\n".join(lines) + "\n"


def _identify(args: argparse.Namespace) -> int:
    from autopilot.maneuver_log import IdentificationError, Unidentifiable, load_csv

    try:
        log = load_csv(args.log)
        turning = load_csv(args.turning) if args.turning else None
    except OSError as exc:
        print(f"error: cannot read {exc.filename}: {exc.strerror}", file=sys.stderr)
        return 2
    except IdentificationError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    from autopilot.identification import Method, fit_nomoto, paper_method, turning_circle_gain  # scipy: read first

    method = Method[METHODS[args.method]]
    try:
        if method is Method.PAPER:
            result = paper_method(log, turning_log=turning)
        elif method is Method.TURNING_CIRCLE:
            result = turning_circle_gain(log)
        else:
            result = fit_nomoto(log, fit_bias=not args.no_bias)
    except IdentificationError as exc:
        print(f"cannot identify ({exc.reason.name}): {exc}", file=sys.stderr)
        return 2 if exc.reason is Unidentifiable.BAD_DATA else 1
    print(format_result(result), end="")
    return 0


def _finite(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
    return value


def _positive(text: str) -> float:
    value = _finite(text)
    if value <= 0.0:
        raise argparse.ArgumentTypeError(f"must be positive, got {text!r}")
    return value


def _non_negative(text: str) -> float:
    value = _finite(text)
    if value < 0.0:
        raise argparse.ArgumentTypeError(f"must be zero or more, got {text!r}")
    return value


def _rudder_angle(text: str) -> float:
    value = _positive(text)
    if value >= 90.0:
        raise argparse.ArgumentTypeError(f"must be below 90 degrees, got {text!r}")
    return value


def _seed(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be zero or more, got {text!r}")
    return value


def _maneuver(args: argparse.Namespace) -> int:
    from autopilot.maneuver_log import save_csv
    from autopilot.maneuver_simulation import simulate_turning_circle, simulate_zigzag
    from autopilot.nomoto import NomotoModel

    try:
        boat = NomotoModel(K=args.K, T=args.T, U=1.0)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    samples = args.duration / args.dt
    if samples < 2.0:
        print(f"error: --duration {args.duration:g} s must be longer than --dt {args.dt:g} s", file=sys.stderr)
        return 2
    if samples > MAX_MANEUVER_SAMPLES:
        print(
            f"error: --duration {args.duration:g} s at --dt {args.dt:g} s is {samples:.3g} samples, "
            f"at most {MAX_MANEUVER_SAMPLES:,} are written",
            file=sys.stderr,
        )
        return 2
    common = {"duration_s": args.duration, "dt": args.dt, "noise_deg": args.noise_deg, "seed": args.seed}
    if args.kind == "zigzag":
        log = simulate_zigzag(boat, rudder_deg=args.rudder_deg, switch_deg=args.rudder_deg, **common)
    else:
        log = simulate_turning_circle(boat, rudder_deg=args.rudder_deg, **common)
    try:
        save_csv(log, args.out)
    except OSError as exc:
        print(f"error: cannot write {exc.filename}: {exc.strerror}", file=sys.stderr)
        return 2
    print(f"wrote {args.out}: {len(log)} samples, {log.duration_s:g} s")
    return 0


def add_commands(commands: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register ``identify`` and ``maneuver`` on a sub-command parser."""
    identify = commands.add_parser("identify", help="identify K and T from a maneuver log (CSV)")
    identify.add_argument("log", help="CSV log: time_s, heading_deg, rudder_deg[, yaw_rate_deg_s]")
    identify.add_argument("--method", choices=sorted(METHODS), default="fit", help="estimator (default: fit)")
    identify.add_argument("--turning", help="turning-circle log for the paper method's K (eq. 26)")
    identify.add_argument("--no-bias", action="store_true", help="do not fit a rudder bias")
    identify.set_defaults(run=_identify)
    maneuver = commands.add_parser("maneuver", help="simulate a zigzag or turning-circle log of a Nomoto boat")
    maneuver.add_argument("kind", choices=["zigzag", "turning-circle"])
    maneuver.add_argument("--K", type=_finite, required=True, help="rudder gain, 1/s")
    maneuver.add_argument("--T", type=_positive, required=True, help="time constant, s")
    maneuver.add_argument("--out", required=True, help="CSV file to write")
    maneuver.add_argument("--rudder-deg", type=_rudder_angle, default=15.0, help="rudder angle (and zigzag switch)")
    maneuver.add_argument("--duration", type=_positive, default=60.0, help="seconds (default 60)")
    maneuver.add_argument("--dt", type=_positive, default=0.1, help="sample time, s (default 0.1)")
    maneuver.add_argument("--noise-deg", type=_non_negative, default=0.5, help="heading noise, deg (default 0.5)")
    maneuver.add_argument("--seed", type=_seed, default=0, help="noise seed, an integer >= 0 (default 0)")
    maneuver.set_defaults(run=_maneuver)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m autopilot.identify_cli", description=__doc__.splitlines()[0])
    add_commands(parser.add_subparsers(dest="command", required=True, metavar="command"))
    args = parser.parse_args(argv)
    code: int = args.run(args)
    return code


if __name__ == "__main__":
    raise SystemExit(main())
