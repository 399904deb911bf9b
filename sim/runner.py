"""The simulator's I/O loop: links in, routing, the flight controller, physics paced against the wall clock.

One thread, no busy-spinning: each turn reads every link (non-blocking), routes and handles what arrived, steps
the boat in control periods up to the simulated time that is due now (``sim.clock.Pacer``), sends the telemetry
that fell due, runs the wall-clock timers, then sleeps in ``select`` on all link sockets until the next control
period is due (at least ``MIN_SLEEP_S``, at most ``MAX_SLEEP_S``), so a message wakes it at once.

A bug never leaves the boat uncontrolled or the vehicle silent: a message handler that raises costs that message
(logged with its sender); a step that raises is logged with the state that caused it (``STEP_ERROR_PREFIX``), the
boat is disarmed in HOLD with a STATUSTEXT (``FlightController.fail_safe``) and the loop goes on answering; the run
then exits 3, and ``sim.process.start_sim`` fails the test that saw it. Only physics that keep failing in that safe
state stop the run (``SimulationError``).
"""

from __future__ import annotations

import contextlib
import select
import sys
import time
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from sim.clock import CONTROL_DT_S, Pacer
from sim.flight_controller import FlightController
from sim.links import Link
from sim.process import STEP_ERROR_PREFIX  # tests look for it in the log
from sim.routing import Router
from sim.statustext import Severity

MIN_SLEEP_S = 0.002
MAX_SLEEP_S = 0.05
MAX_STEPS_PER_TURN = 250  # bounded work per turn, so links are read even when the physics cannot keep up


def send_on(links: Sequence[Link], link: int | None, msg) -> None:
    """The flight controller's ``send``: on ``links[link]``, or on every link for ``None``."""
    for each in links if link is None else (links[link],):
        each.send(msg)


MAX_STEP_TRACEBACKS = 3  # full reports for the first failures; later ones are counted in one line each
#: this many failed steps in a row, with the boat already disarmed in HOLD, means the physics itself is broken:
#: the run stops (a frozen boat must not go on heartbeating as if all were well)
MAX_CONSECUTIVE_STEP_ERRORS = 10


class SimulationError(RuntimeError):
    """The boat's step keeps raising even in the safe state (disarmed, HOLD): the run cannot go on honestly.

    The message says when and in what state; ``__cause__`` carries the last exception and its traceback.
    """


@dataclass
class LoopStats:
    turns: int = 0
    steps: int = 0
    handler_errors: int = 0
    step_errors: int = 0
    consecutive_step_errors: int = 0


class Runner:
    """Drives ``fc`` over ``links`` until ``should_stop()`` or ``stop_after_s`` of simulated time."""

    def __init__(
        self,
        fc: FlightController,
        links: Sequence[Link],
        router: Router,
        pacer: Pacer,
        *,
        control_dt_s: float = CONTROL_DT_S,
        stop_after_s: float | None = None,
    ) -> None:
        self.fc = fc
        self.links = list(links)
        self.router = router
        self.pacer = pacer
        self.control_dt_s = control_dt_s
        self.stop_after_s = stop_after_s
        self.stats = LoopStats()

    def poll_links(self) -> None:
        for link in self.links:
            for msg in link.receive():
                decision = self.router.route(link.index, msg)
                for target in decision.forward_to:
                    self.links[target].forward(msg)
                if decision.local:
                    self._handle(link.index, msg)

    def _handle(self, link: int, msg) -> None:
        """Hand ``msg`` to the flight controller; a bug triggered by one message must not stop the vehicle."""
        try:
            if msg.get_type() == "SETUP_SIGNING":
                self._setup_signing(msg)
                return
            self.fc.handle(link, msg)
        except Exception:  # noqa: BLE001 - logged with its traceback, the loop goes on
            self.stats.handler_errors += 1
            print(f"usv-sim: error handling {msg.get_type()} from {msg.get_srcSystem()}/{msg.get_srcComponent()}:\n"
                  f"{traceback.format_exc()}", file=sys.stderr, flush=True)  # fmt: skip

    def _setup_signing(self, msg) -> None:
        """SETUP_SIGNING as ArduPilot takes it: refused while armed; the key (all zeros: none) set on every link at
        once, with one replay table. Kept until the simulator stops (ArduPilot stores it); no ACK, as ArduPilot."""
        if self.fc.armed:
            self.fc.statustext(Severity.ERROR, "ERROR: Won't setup signing when armed")
            return
        key = bytes(msg.secret_key)
        streams: dict[tuple[int, int, int], int] = {}
        for link in self.links:
            if any(key):
                link.enable_signing(key, streams=streams)
                link.mav.signing.timestamp = max(link.mav.signing.timestamp, int(msg.initial_timestamp))
            else:
                link.disable_signing()
        self.fc.statustext(Severity.INFO, "signing key set" if any(key) else "signing disabled")

    def _step_failed(self, exc: Exception) -> None:
        """A bug in the boat's step (physics or navigator): log it with the state that caused it, then disarm and
        HOLD with a STATUSTEXT (``FlightController.fail_safe``), so a ground station sees what happened and the
        boat is not left uncontrolled. The exit status of the run then says it failed (``usv-sim`` exits 3)."""
        self.stats.step_errors += 1
        n = self.stats.step_errors
        if n <= MAX_STEP_TRACEBACKS:
            print(f"{STEP_ERROR_PREFIX} #{n}: the boat's step raised {type(exc).__name__}: {exc}\n"
                  f"state: {self.fc.describe_state()}\n{traceback.format_exc()}", file=sys.stderr, flush=True)
        else:
            print(f"{STEP_ERROR_PREFIX} #{n}: {type(exc).__name__}: {exc} (see the first report)", file=sys.stderr,
                  flush=True)  # fmt: skip
        self.stats.consecutive_step_errors += 1
        if self.stats.consecutive_step_errors >= MAX_CONSECUTIVE_STEP_ERRORS:
            fc = self.fc
            raise SimulationError(
                f"simulation stopped at {fc.time_s:.2f} s simulated (mode {fc.mode.name}, "
                f"{'armed' if fc.armed else 'disarmed'}, mission item {fc.mission_store.current_seq}): the boat's "
                f"step raised {type(exc).__name__}: {exc} {n} times, {MAX_CONSECUTIVE_STEP_ERRORS} in a row"
            ) from exc
        self.fc.fail_safe(f"{type(exc).__name__}: {exc}")

    def turn(self) -> float:
        """One turn of the loop; returns how long to sleep (wall seconds)."""
        self.stats.turns += 1
        self.poll_links()
        target = self.pacer.sim_target(self.fc.time_s)
        steps = 0
        while self.fc.time_s + self.control_dt_s <= target + 1e-9 and steps < MAX_STEPS_PER_TURN:
            try:
                self.fc.step(self.control_dt_s)
            except Exception as exc:  # noqa: BLE001 - a bug: reported, the boat made safe, the vehicle answers on
                self._step_failed(exc)
                break  # the rest of this turn's steps would only fail the same way
            self.stats.consecutive_step_errors = 0
            self.fc.send_telemetry()
            steps += 1
        self.stats.steps += steps
        self.fc.tick()
        wait = self.pacer.wall_until(self.fc.time_s + self.control_dt_s)
        return min(MAX_SLEEP_S, max(MIN_SLEEP_S, wait))

    def run(self, should_stop: Callable[[], bool] = lambda: False) -> None:
        self.fc.send_telemetry()  # first heartbeat at once
        while not should_stop():
            if self.stop_after_s is not None and self.fc.time_s >= self.stop_after_s:
                return
            wait = self.turn()
            fds = [fd for link in self.links for fd in link.filenos()]
            if fds:
                with contextlib.suppress(InterruptedError):  # a signal: the loop checks should_stop next
                    select.select(fds, [], [], wait)
            else:
                time.sleep(wait)
