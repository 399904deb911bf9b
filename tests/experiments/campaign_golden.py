"""The comparison campaign's numbers, held: every metric of its 210 runs as they were when the README's table was made.

``tests/experiments/fixtures/comparison_metrics.json`` holds the spec's fingerprint and, per run id, the run's
status and metric columns (floats as ``repr``, so bit for bit; NaN and inf as JSON's common extension). A speed-up
of the simulator, the sensors, the controllers or the campaign loop must leave every one unchanged:
tests/experiments/test_campaign_golden.py re-runs a few of the runs and checks the README's table against these
rows; ``python -m benchmarks campaign`` checks all 210 (it runs the campaign anyway), as does

    python -m tests.experiments.campaign_golden OUT          # OUT: a finished comparison campaign's --out
    python -m tests.experiments.campaign_golden OUT --write  # after a change meant to move the numbers

(``python -m experiments campaign examples/campaigns/comparison.toml --out OUT`` makes OUT; ``--serial`` or Ray,
the rows are the same.)
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

from experiments.campaign.metrics import METRIC_COLUMNS
from experiments.campaign.results import read_journal
from experiments.campaign.spec import CampaignSpec, load_spec

REPO = Path(__file__).resolve().parents[2]
SPEC = REPO / "examples" / "campaigns" / "comparison.toml"
GOLDEN = Path(__file__).with_name("fixtures") / "comparison_metrics.json"
COLUMNS = ("status", *METRIC_COLUMNS)


def held(row: dict[str, Any]) -> dict[str, Any]:
    """The columns of a row the golden file holds."""
    return {k: row.get(k) for k in COLUMNS}


def load_golden() -> dict[str, Any]:
    return json.loads(GOLDEN.read_text(encoding="utf-8"))


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    return type(a) is type(b) and a == b


def differences(rows: dict[str, dict[str, Any]], golden: dict[str, Any]) -> list[str]:
    """Every run id and column where ``rows`` (row dicts by run id) differ from the golden runs they hold."""
    out = []
    for run_id, row in rows.items():
        want = golden["runs"].get(run_id)
        if want is None:
            out.append(f"{run_id}: not in {GOLDEN.name}")
            continue
        got = held(row)
        out += [f"{run_id}: {k} = {got[k]!r}, held {want[k]!r}" for k in COLUMNS if not _same(got[k], want[k])]
    return out


def check_spec(spec: CampaignSpec, golden: dict[str, Any]) -> str | None:
    """None if ``spec`` is the campaign the golden file was made from, else why not."""
    if spec.fingerprint() != golden["fingerprint"]:
        return f"{SPEC.name} changed since {GOLDEN.name} was written: its runs are other runs"
    return None


def _dumps(golden: dict[str, Any]) -> str:
    """JSON with one line per run (a changed run is one changed line in a diff)."""
    runs = ",\n".join(f"  {json.dumps(k)}: {json.dumps(v)}" for k, v in golden["runs"].items())
    return (f'{{"spec": {json.dumps(golden["spec"])}, "fingerprint": {json.dumps(golden["fingerprint"])},\n'
            f' "runs": {{\n{runs}\n}}}}\n')


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tests.experiments.campaign_golden", description=__doc__)
    parser.add_argument("out", type=Path, help="a finished comparison campaign's --out directory")
    parser.add_argument("--write", action="store_true", help="write the golden file from OUT (all 210 runs)")
    args = parser.parse_args(argv)
    spec = load_spec(SPEC)
    rows = {k: e["row"] for k, e in read_journal(args.out).items()}
    if args.write:
        if set(rows) != {r.run_id for r in spec.runs}:
            print(f"{args.out} does not hold every run of {SPEC.name}", file=sys.stderr)
            return 1
        golden = {"spec": SPEC.name, "fingerprint": spec.fingerprint(),
                  "runs": {r.run_id: held(rows[r.run_id]) for r in spec.runs}}  # fmt: skip
        GOLDEN.write_text(_dumps(golden), encoding="utf-8")
        print(f"wrote {GOLDEN} ({len(rows)} runs)")
        return 0
    golden = load_golden()
    problems = [p for p in (check_spec(spec, golden),) if p] + differences(rows, golden)
    for line in problems[:40]:
        print(line)
    print(f"{len(rows)} runs checked against {GOLDEN.name}: {'identical' if not problems else 'DIFFERENT'}")
    return 1 if problems else 0


if __name__ == "__main__":
    raise SystemExit(main())
