"""The README's comparison table (examples/campaigns/comparison.toml, 210 runs) stays what it is: a few of its runs
flown again give the held metrics bit for bit, and the table is the summary of the held rows
(``tests/experiments/campaign_golden``; ``python -m benchmarks campaign`` checks all 210 runs)."""

from __future__ import annotations

import re

import pytest

from experiments.campaign.results import SUMMARY_METRICS, summary_table
from experiments.campaign.run import execute
from experiments.campaign.spec import load_spec
from tests.experiments.campaign_golden import REPO, SPEC, check_spec, differences, load_golden

#: the README's names for the controllers and sea states of the table
README_CONTROLLERS = {
    "MPC + estimator (recommended)": "mpc-recommended",
    "MPC + observer (paper)": "mpc-paper",
    "MPC, no observer (paper)": "mpc-paper-no-observer",
    "LOS + PID": "los-pid",
    "ArduPilot-style L1 (AUTO)": "auto",
}
README_COLUMNS = ("XTE RMS straight", "XTE p95 straight", "XTE max straight", "XTE RMS corners", "XTE max corners",
                  "rudder travel (deg/s)")  # fmt: skip
SUMMARY_COLUMNS = {  # README column -> summary.md column
    "XTE RMS straight": "XTE RMS straight (m)", "XTE p95 straight": "XTE p95 straight (m)",
    "XTE max straight": "XTE max straight (m)", "XTE RMS corners": "XTE RMS corners (m)",
    "XTE max corners": "XTE max corners (m)", "rudder travel (deg/s)": "rudder travel (deg/s)",
}  # fmt: skip


@pytest.fixture(scope="module")
def spec():
    return load_spec(SPEC)


@pytest.fixture(scope="module")
def golden(spec):
    held = load_golden()
    assert check_spec(spec, held) is None
    assert set(held["runs"]) == {r.run_id for r in spec.runs}
    return held


def test_a_run_of_each_controller_gives_the_held_metrics_bit_for_bit(spec, golden):
    controllers = list(dict.fromkeys(r.controller for r in spec.runs))
    seas = sorted({r.sea_index for r in spec.runs})
    # each controller in another sea state and seed, so every boat/sea code path meets the held numbers
    chosen = [next(r for r in spec.runs if r.controller == c and r.sea_index == seas[i % len(seas)]
                   and r.seed == 1 + i) for i, c in enumerate(controllers)]  # fmt: skip
    rows = {r.run_id: execute(r) for r in chosen}
    assert all(row["status"] == "ok" for row in rows.values()), rows
    assert differences(rows, golden) == []


def _readme_table() -> list[list[str]]:
    text = (REPO / "README.md").read_text(encoding="utf-8")
    start = text.index("**Across seas**")
    lines = text[start:].splitlines()
    head = next(i for i, line in enumerate(lines) if line.startswith("| sea state |"))
    table = []
    for line in lines[head:]:
        if not line.startswith("|"):
            break
        table.append([cell.strip() for cell in line.strip("|").split("|")])
    return table


def _sea_label(readme: str) -> str:
    match = re.fullmatch(r"current ([\d.]+), wave ([\d.]+)", readme)
    assert match, f"unexpected sea state {readme!r} in the README's table"
    return f"current_speed_m_s={match[1]}, wave_height_m={match[2]}"


def test_the_readme_comparison_table_is_the_summary_of_the_held_runs(spec, golden):
    rows = [{**r.describe(), **golden["runs"][r.run_id]} for r in spec.runs]
    summary = [[c.strip() for c in line.strip("|").split("|")] for line in
               summary_table(rows, list(README_CONTROLLERS.values())).splitlines()]  # fmt: skip
    s_head = summary[0]
    by_key = {(line[0], line[1]): dict(zip(s_head, line, strict=True)) for line in summary[2:]}
    table = _readme_table()
    head = table[0]
    assert head[:2] == ["sea state", "controller"] and tuple(head[2:]) == README_COLUMNS
    assert {title for _, title in SUMMARY_METRICS} >= set(SUMMARY_COLUMNS.values())
    sea = ""
    checked = 0
    for line in table[2:]:
        sea = _sea_label(line[0]) if line[0] else sea
        want = by_key[(sea, README_CONTROLLERS[line[1]])]
        assert [want[SUMMARY_COLUMNS[c]] for c in README_COLUMNS] == line[2:], (sea, line[1])
        checked += 1
    assert checked >= 10
