"""Executing a campaign: serially in this process, or one Ray task per run, with resume and a progress bar.

Both executors write every finished run to the journal as it comes back (``experiments.campaign.results``), so a
campaign stopped at any point and started again with the same spec and ``--out`` does only the runs not yet
recorded: every run exactly once. On Ray, in-process runs go several to a task (``batch_size``: a task costs Ray
about a millisecond, a short run not much more), at most ``IN_FLIGHT_PER_CPU`` tasks per cluster CPU are submitted
at a time and results are taken with ``ray.wait`` as they finish (in any order; the files are written in campaign
order). A task that Ray itself loses (its worker died, after Ray's retries) records each of its runs as a failed
run with the error, like a run whose code raised.
"""

from __future__ import annotations

import logging
import math
import os
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

from experiments.campaign.ray_token import refused_message
from experiments.campaign.results import (
    Journal,
    ordered_rows,
    prepare_out,
    read_journal,
    write_plots,
    write_rows,
    write_summary,
)
from experiments.campaign.run import execute, failed_row
from experiments.campaign.spec import CampaignSpec, RunSpec

IN_FLIGHT_PER_CPU = 4
#: runs per Ray task: at most MAX_BATCH, and few enough that every CPU gets TASKS_PER_CPU tasks (so the last tasks
#: end close together); SITL runs (seconds each, a simulator process apiece) one per task
MAX_BATCH = 8
TASKS_PER_CPU = 4
RAY_INSTALL_HINT = "pip install 'usv-mpc[campaign]' (or: pip install ray pyarrow)"
LOCAL_NODE = "local"


class RayUnavailable(RuntimeError):
    """Ray cannot run this campaign as asked; the message (one line) says what to do."""


class RayMissing(RayUnavailable):
    """Ray is not installed; the message says how to install it."""


class RayTokenRefused(RayUnavailable):
    """The cluster refused this machine's authentication token (or it has none); the message says what to do."""


class Progress:
    """Runs done, failed, rate and time left, on one line (redrawn on a terminal, a line every few seconds else)."""

    def __init__(self, total: int, already: int, stream: TextIO | None, *, interval_s: float = 5.0) -> None:
        self.total, self.already, self.stream = total, already, stream
        self.done = self.failed = 0
        self.started = time.monotonic()
        self._last = -math.inf
        self._interval = interval_s
        self._tty = bool(stream is not None and hasattr(stream, "isatty") and stream.isatty())

    def line(self) -> str:
        count = self.already + self.done
        elapsed = time.monotonic() - self.started
        rate = self.done / elapsed if elapsed > 0 else 0.0
        left = (self.total - count) / rate if rate > 0 else math.inf
        width = 24
        filled = int(width * count / self.total) if self.total else width
        eta = "--:--" if not math.isfinite(left) else f"{int(left // 60):d}:{int(left % 60):02d}"
        failed = f", {self.failed} failed" if self.failed else ""
        return (f"[{'#' * filled}{'.' * (width - filled)}] {count}/{self.total} runs{failed}, "
                f"{rate * 60:.0f} runs/min, {eta} left")  # fmt: skip

    def update(self, ok: bool) -> None:
        self.done += 1
        self.failed += 0 if ok else 1
        self._draw(final=False)

    def _draw(self, final: bool) -> None:
        if self.stream is None:
            return
        now = time.monotonic()
        if self._tty:
            self.stream.write("\r" + self.line() + ("\n" if final else ""))
        elif final or now - self._last >= self._interval:
            self.stream.write(self.line() + "\n")
        else:
            return
        self._last = now
        self.stream.flush()

    def finish(self) -> None:
        self._draw(final=True)


@dataclass(frozen=True)
class CampaignReport:
    """What a call of ``run_campaign`` did."""

    total: int
    skipped: int  # already in the journal (resumed)
    ran: int
    failed: int  # of all recorded runs
    wall_s: float  # running the runs (after Ray started)
    startup_s: float  # starting or joining Ray, and readying a worker per CPU (0 serially)
    nodes: tuple[str, ...]  # nodes that ran this call's runs
    files: tuple[Path, ...]


Record = Callable[[dict[str, Any], str, float, float], None]  # row, node, wall s, CPU s


def _timed(run: RunSpec) -> tuple[dict[str, Any], float, float]:
    """The run's row, wall seconds and CPU seconds of this process."""
    wall, cpu = time.perf_counter(), time.process_time()
    row = execute(run)
    return row, time.perf_counter() - wall, time.process_time() - cpu


def _serial(pending: Sequence[RunSpec], record: Record) -> None:
    for run in pending:
        row, wall, cpu = _timed(run)
        record(row, LOCAL_NODE, wall, cpu)


def batch_size(runs: int, cpus: int, fidelity: str) -> int:
    """How many of ``runs`` pending runs one Ray task does, on a cluster of ``cpus`` CPUs."""
    if fidelity == "sitl":
        return 1
    return max(1, min(MAX_BATCH, runs // (TASKS_PER_CPU * max(1, cpus))))


def _task(runs: Sequence[RunSpec]) -> list[tuple[dict[str, Any], str, float, float]]:
    """Body of one Ray task: per run, its row, the id of the node that ran it, its wall and CPU seconds."""
    import ray

    node = ray.get_runtime_context().get_node_id()
    done = []
    for run in runs:
        row, wall, cpu = _timed(run)
        done.append((row, node, wall, cpu))
    return done


def _warm() -> None:
    """A Ray worker's first task: import what the runs need (numpy, scipy.linalg, OSQP, the simulator, the
    controllers: a second or more a worker), so that it counts in starting Ray, not in the first runs' time."""
    from scipy.linalg import expm  # noqa: F401  (imported by the MPC's first discretisation otherwise)


def warm_workers(ray: Any) -> None:
    """One ``_warm`` task per cluster CPU, run at once: each starts (and readies) a worker."""
    cpus = max(1, int(ray.cluster_resources().get("CPU", 1)))
    warm = ray.remote(num_cpus=1, max_retries=2)(_warm)
    ray.get([warm.remote() for _ in range(cpus)])


def import_ray() -> Any:
    try:
        import ray
    except ImportError:
        raise RayMissing(f"Ray is not installed: {RAY_INSTALL_HINT}; or run without Ray: --serial") from None
    return ray


def init_ray(address: str | None, num_cpus: int | None) -> Any:
    """``ray.init`` on the local cores (``num_cpus``, default all), or joining the cluster at ``address``.

    A local cluster uses this machine's token (Ray >= 2.61 creates ``~/.ray/auth_token`` when there is none); a
    cluster at ``address`` needs the head's token: refused, ``RayTokenRefused`` says what to do.
    """
    ray = import_ray()
    quiet = {"include_dashboard": False, "log_to_driver": False, "logging_level": logging.WARNING}
    try:
        if address:
            ray.init(address=address, **quiet)
        else:
            # "local": always a new cluster of this machine's cores, never one a file in /tmp/ray points at
            ray.init(address="local", num_cpus=num_cpus, **quiet)
    except ray.exceptions.AuthenticationError:
        raise RayTokenRefused(refused_message(address, os.environ, Path.home())) from None
    return ray


def _ray(pending: Sequence[RunSpec], record: Record, ray: Any) -> None:
    remote = ray.remote(num_cpus=1, max_retries=2)(_task)
    cpus = max(1, int(ray.cluster_resources().get("CPU", 1)))
    window = IN_FLIGHT_PER_CPU * cpus
    size = batch_size(len(pending), cpus, pending[0].fidelity)
    queue = [list(pending[i : i + size]) for i in range(0, len(pending), size)]
    queue.reverse()  # pop() from the end submits in campaign order
    in_flight: dict[Any, list[RunSpec]] = {}
    while queue or in_flight:  # bounded: every pass submits or takes back at least one task, or waits 1 s
        while queue and len(in_flight) < window:
            batch = queue.pop()
            in_flight[remote.remote(batch)] = batch
        ready, _ = ray.wait(list(in_flight), num_returns=1, timeout=1.0)
        for ref in ready:
            batch = in_flight.pop(ref)
            try:
                done = ray.get(ref)
            except Exception as exc:  # the task was lost (worker died after Ray's retries): its runs failed
                first = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
                error = f"Ray lost the task: {type(exc).__name__}: {first}"
                done = [(failed_row(run, error), "?", math.nan, math.nan) for run in batch]
            for row, node, wall, cpu in done:
                record(row, node, wall, cpu)


def run_campaign(
    spec: CampaignSpec,
    out: Path,
    *,
    use_ray: bool = True,
    address: str | None = None,
    num_cpus: int | None = None,
    fmt: str = "parquet",
    plots: bool = True,
    progress: TextIO | None = sys.stderr,
    ray_module: Any = None,
) -> CampaignReport:
    """Run every run of ``spec`` not yet recorded in ``out``, then write rows, summary and plots.

    ``ray_module``: an already initialised ``ray`` (benchmarks reuse one cluster); else ``init_ray`` is called
    (and ``ray.shutdown`` at the end) when ``use_ray``.
    """
    prepare_out(out, spec)
    done = read_journal(out)
    pending = [r for r in spec.runs if r.run_id not in done]
    started = time.monotonic()
    startup = 0.0
    ray, own_ray = ray_module, False
    if pending and use_ray:
        if ray is None:  # before the bar and the journal: a missing Ray or a refused token prints its error only
            ray, own_ray = init_ray(address, num_cpus), True
        try:
            warm_workers(ray)
        except BaseException:
            if own_ray:
                ray.shutdown()
            raise
        startup = time.monotonic() - started
        started = time.monotonic()
    nodes: set[str] = set()
    try:
        bar = Progress(len(spec.runs), len(spec.runs) - len(pending), progress)
        bar.started = started
        journal = Journal(out)

        def record(row: dict[str, Any], node: str, wall: float, cpu: float) -> None:
            journal.write(row, node, wall, cpu)
            nodes.add(node)
            bar.update(row["status"] == "ok")

        try:
            if pending and use_ray:
                _ray(pending, record, ray)
            elif pending:
                _serial(pending, record)
        finally:
            journal.close()
            bar.finish()
    finally:
        if own_ray:
            ray.shutdown()
    wall = time.monotonic() - started
    rows = ordered_rows(spec, read_journal(out))
    files = [write_rows(out, rows, fmt), write_summary(out, spec, rows)]
    if plots and rows:
        files += write_plots(out, spec, rows)
    failed = sum(1 for r in rows if r["status"] != "ok")
    return CampaignReport(len(spec.runs), len(spec.runs) - len(pending), len(pending), failed, wall, startup,
                          tuple(sorted(nodes)), tuple(files))  # fmt: skip
