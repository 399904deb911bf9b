"""A campaign's output directory: the run journal (the source of truth, for resume), rows, summary and plots.

Layout of ``--out DIR``:

- ``campaign.json``: the campaign's name, fidelity, run count and fingerprint (``CampaignSpec.fingerprint``); a
  directory holding another campaign is refused rather than mixed.
- ``runs.jsonl``: one JSON line per finished run, appended and flushed as each run comes back: ``{"row": {...},
  "node": ..., "wall_s": ..., "cpu_s": ...}`` (the node that ran it, the run's wall and CPU seconds). ``row`` is
  what the run function returned (floats written with ``repr``, so they read back bit-identical; NaN and inf as
  JSON's common extension). A line cut short by a kill is dropped on reading and the run is done again.
- ``results.parquet`` (or ``results.csv``): every row in campaign order, written at the end.
- ``summary.md``: per controller and sea state, mean over seeds of each metric, completion and failures.
- ``xte_boxplot.png``: cross-track error on straight legs per controller, one panel per sea state;
  ``xte_vs_current.png``: mean straight-leg XTE against current speed per controller.
"""

from __future__ import annotations

import json
import math
import os
from collections import defaultdict
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any, TextIO

from experiments.campaign.spec import CampaignSpec

JOURNAL = "runs.jsonl"
MANIFEST = "campaign.json"
FORMATS = ("parquet", "csv")


class OutputError(ValueError):
    """The output directory cannot be used (another campaign's, or not writable); the message says why."""


def prepare_out(out: Path, spec: CampaignSpec) -> None:
    """Create ``out`` (or check that it holds this same campaign, to resume it)."""
    manifest = {"name": spec.name, "fidelity": spec.fidelity, "runs": len(spec.runs), "fingerprint": spec.fingerprint()}
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot create --out {out}: {exc.strerror or exc}") from None
    path = out / MANIFEST
    if path.exists():
        try:
            old = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise OutputError(f"--out {out}: {MANIFEST} is unreadable ({exc}); use an empty directory") from None
        if old.get("fingerprint") != manifest["fingerprint"]:
            raise OutputError(
                f"--out {out} holds another campaign ({old.get('name')!r}, {old.get('runs')} runs, fidelity "
                f"{old.get('fidelity')}): the spec or the fidelity changed since; use a new --out directory"
            )
        return
    if (out / JOURNAL).exists():
        raise OutputError(f"--out {out} has a {JOURNAL} but no {MANIFEST}; use an empty directory")
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(manifest, indent=1) + "\n", encoding="utf-8")
    os.replace(tmp, path)


def read_journal(out: Path) -> dict[str, dict[str, Any]]:
    """Finished runs by run id (a cut-short last line is dropped; a run recorded twice keeps its first record)."""
    path = out / JOURNAL
    done: dict[str, dict[str, Any]] = {}
    if not path.exists():
        return done
    with path.open("r", encoding="utf-8") as f:
        for line in f:
            if not line.endswith("\n"):
                break  # the last write was cut short
            try:
                entry = json.loads(line)
            except ValueError:
                continue
            row = entry.get("row") if isinstance(entry, dict) else None
            if isinstance(row, dict) and isinstance(row.get("run_id"), str):
                done.setdefault(row["run_id"], entry)
    return done


class Journal:
    """Append-only writer of ``runs.jsonl``; a cut-short last line is cut off before appending."""

    def __init__(self, out: Path) -> None:
        path = out / JOURNAL
        if path.exists():
            data = path.read_bytes()
            keep = data.rfind(b"\n") + 1
            if keep != len(data):
                with path.open("r+b") as f:
                    f.truncate(keep)
        self._file: TextIO = path.open("a", encoding="utf-8")

    def write(self, row: dict[str, Any], node: str, wall_s: float, cpu_s: float) -> None:
        self._file.write(json.dumps({"row": row, "node": node, "wall_s": wall_s, "cpu_s": cpu_s}) + "\n")
        self._file.flush()
        os.fsync(self._file.fileno())

    def close(self) -> None:
        self._file.close()


def ordered_rows(spec: CampaignSpec, done: dict[str, dict[str, Any]]) -> list[dict[str, Any]]:
    """The finished rows in campaign order."""
    return [done[r.run_id]["row"] for r in spec.runs if r.run_id in done]


def write_rows(out: Path, rows: Sequence[dict[str, Any]], fmt: str) -> Path:
    """``results.parquet`` (needs pyarrow) or ``results.csv``; returns the path written."""
    columns: list[str] = []
    for row in rows:
        columns += [k for k in row if k not in columns]
    if fmt == "parquet":
        import pyarrow as pa
        import pyarrow.parquet as pq

        table = pa.table({c: [row.get(c) for row in rows] for c in columns})
        path = out / "results.parquet"
        pq.write_table(table, path)
        return path
    import csv

    path = out / "results.csv"
    with path.open("w", newline="", encoding="utf-8") as f:
        writer = csv.DictWriter(f, fieldnames=columns)
        writer.writeheader()
        for row in rows:
            writer.writerow({k: (repr(v) if isinstance(v, float) else v) for k, v in row.items()})
    return path


SUMMARY_METRICS = (
    ("xte_rms_straight_m", "XTE RMS straight (m)"),
    ("xte_p95_straight_m", "XTE p95 straight (m)"),
    ("xte_max_straight_m", "XTE max straight (m)"),
    ("xte_rms_corner_m", "XTE RMS corners (m)"),
    ("xte_max_corner_m", "XTE max corners (m)"),
    ("settling_mean_s", "settling (s)"),
    ("rudder_travel_deg_s", "rudder travel (deg/s)"),
)


def _mean(values: Iterable[float]) -> float:
    vals = [v for v in values if isinstance(v, int | float) and not math.isnan(v)]
    return sum(vals) / len(vals) if vals else math.nan


def _fmt(value: float) -> str:
    if math.isnan(value):
        return "-"
    if math.isinf(value):
        return "never"
    return f"{value:.2f}"


def summary_table(rows: Sequence[dict[str, Any]], controllers: Sequence[str]) -> str:
    """Markdown: one line per (sea state, controller), metrics averaged over seeds and missions (ok runs only).

    Settling is averaged over runs whose every leg settled; "settled" is the share of such runs."""
    groups: dict[tuple[str, str], list[dict[str, Any]]] = defaultdict(list)
    seas: list[str] = []
    for row in rows:
        groups[(row["sea_label"], row["controller"])].append(row)
        if row["sea_label"] not in seas:
            seas.append(row["sea_label"])
    head = ["sea state", "controller", "runs", "completed", "settled"] + [title for _, title in SUMMARY_METRICS]
    lines = ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    for sea in seas:
        for controller in controllers:
            group = groups.get((sea, controller), [])
            if not group:
                continue
            ok = [r for r in group if r["status"] == "ok"]
            failed = len(group) - len(ok)
            completed = sum(1 for r in ok if r["completed"])
            settled = [r for r in ok if math.isfinite(r["settling_max_s"])]
            cells = [sea, controller, f"{len(group)}" + (f" ({failed} failed)" if failed else ""),
                     f"{completed}/{len(group)}", f"{len(settled)}/{len(group)}"]  # fmt: skip
            for key, _title in SUMMARY_METRICS:
                source = settled if key == "settling_mean_s" else ok
                cells.append(_fmt(_mean(r[key] for r in source)))
            lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def write_summary(out: Path, spec: CampaignSpec, rows: Sequence[dict[str, Any]]) -> Path:
    controllers = list(dict.fromkeys(r.controller for r in spec.runs))
    failed = [r for r in rows if r["status"] != "ok"]
    text = [f"# Campaign {spec.name}: {len(rows)} of {len(spec.runs)} runs ({spec.fidelity})\n",
            "Means over seeds and missions; XTE is the true distance to the mission's polyline.\n",
            summary_table(rows, controllers)]  # fmt: skip
    if failed:
        text.append(f"\n## Failed runs ({len(failed)})\n")
        text += [f"- `{r['run_id']}` (seed {r['seed']}): {r['error']}\n" for r in failed]
    path = out / "summary.md"
    path.write_text("\n".join(text), encoding="utf-8")
    return path


def write_plots(out: Path, spec: CampaignSpec, rows: Sequence[dict[str, Any]]) -> list[Path]:
    """Box plots of straight-leg XTE per controller for each sea state; mean XTE against current speed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = [r for r in rows if r["status"] == "ok" and math.isfinite(r["xte_rms_straight_m"])]
    controllers = list(dict.fromkeys(r.controller for r in spec.runs))
    seas = list(dict.fromkeys(r.sea_label for r in spec.runs))
    written: list[Path] = []
    cols = min(4, len(seas))
    nrows = math.ceil(len(seas) / cols)
    fig, axes = plt.subplots(nrows, cols, figsize=(4.0 * cols, 3.2 * nrows), squeeze=False, sharey=True)
    for i, sea in enumerate(seas):
        ax = axes[i // cols][i % cols]
        data = [[r["xte_rms_straight_m"] for r in ok if r["sea_label"] == sea and r["controller"] == c]
                for c in controllers]  # fmt: skip
        ax.boxplot([d if d else [math.nan] for d in data], showfliers=True)
        ax.set_xticks(range(1, len(controllers) + 1), controllers, rotation=30, ha="right", fontsize=7)
        ax.set_title(sea, fontsize=8)
        ax.set_yscale("symlog", linthresh=1.0)
        if i % cols == 0:
            ax.set_ylabel("XTE RMS, straight legs (m)")
    for j in range(len(seas), nrows * cols):
        axes[j // cols][j % cols].set_visible(False)
    fig.suptitle(f"{spec.name}: cross-track error per controller and sea state")
    fig.tight_layout()
    path = out / "xte_boxplot.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    written.append(path)

    fig, ax = plt.subplots(figsize=(6.0, 4.0))
    for c in controllers:
        by_speed: dict[float, list[float]] = defaultdict(list)
        for r in ok:
            if r["controller"] == c:
                by_speed[float(r.get("current_speed_m_s", 0.0))].append(r["xte_rms_straight_m"])
        speeds = sorted(by_speed)
        ax.plot(speeds, [_mean(by_speed[s]) for s in speeds], marker="o", label=c)
    ax.set_xlabel("current speed (m/s)")
    ax.set_ylabel("mean XTE RMS, straight legs (m)")
    ax.set_yscale("symlog", linthresh=1.0)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    path = out / "xte_vs_current.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    written.append(path)
    return written
