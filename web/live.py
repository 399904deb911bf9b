"""The live view's fan-out: one broadcaster builds each frame once, every WebSocket client gets the newest one.

A frame is sent when telemetry changed (woken from the MAVLink receive thread, coalesced, at most ``MAX_PUSH_HZ``)
and at least ``stream_hz`` times a second even when nothing arrives (link ages grow; a lost link shows). The frame
is serialised once and handed to each client's slot, newest wins: a slow or stuck client misses frames, it never
delays the others or the app. A client that connects (or reconnects) first gets a ``hello`` with the history of
every boat (track and plot series of the last ``history_s``), then frames each carrying the rows added since, so
two browsers show the same state and a reconnecting one catches up.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import threading
import time
from typing import Any

from web.api.live_messages import HelloMessage, StateMessage
from web.api.schemas import VehiclePublic
from web.fleet import Fleet
from web.link_view import LINK_COLUMNS

_log = logging.getLogger(__name__)
MAX_PUSH_HZ = 25.0
#: the plots' columns of a history row (a .tlog's replay has the same: web.tlog_replay), then the link's figures;
#: xte_sd_m: the companion's 1-sigma on its cross-track estimate (the plot's band)
PLOT_COLUMNS = ("t", "lat", "lon", "xte_fc_m", "xte_companion_m", "rudder_pct", "companion_cmd", "yaw_dist",
                "xte_sd_m")
HISTORY_COLUMNS = (*PLOT_COLUMNS, *LINK_COLUMNS)


class Client:
    """One WebSocket's outbox: a single slot holding the newest frame."""

    def __init__(self) -> None:
        self.frame: str | None = None
        self.ready = asyncio.Event()
        self.dropped = 0

    def offer(self, frame: str) -> None:
        if self.frame is not None:
            self.dropped += 1
        self.frame = frame
        self.ready.set()

    async def next(self) -> str:
        await self.ready.wait()
        self.ready.clear()
        frame, self.frame = self.frame, None
        assert frame is not None
        return frame


class LiveHub:
    def __init__(self, fleet: Fleet, *, stream_hz: float, stale_after_s: float, extra: Any = None) -> None:
        self.fleet = fleet
        self.stream_hz = stream_hz
        self.stale_after_s = stale_after_s
        self.clients: set[Client] = set()
        self.frames_sent = 0
        self.log_revision = 0
        self._changed: asyncio.Event | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._pending = threading.Event()
        self._task: asyncio.Task | None = None
        self._stopping = False
        self._last_failure: str | None = None

    def start(self) -> None:
        self._loop = asyncio.get_running_loop()
        self._changed = asyncio.Event()
        self.fleet.add_listener(self._from_thread)
        self._task = asyncio.create_task(self._run(), name="live broadcaster")

    async def stop(self) -> None:
        """End the broadcaster. Cancelled again until it ends: Python 3.11's ``asyncio.wait_for`` can swallow a
        cancellation that arrives as the event it waits on is set (telemetry sets it many times a second)."""
        self._stopping = True
        task = self._task
        while task is not None and not task.done():
            task.cancel()
            await asyncio.wait({task}, timeout=0.5)

    def touch(self) -> None:
        """Something the page shows changed outside telemetry (command log): push a frame soon (any thread)."""
        self.log_revision += 1
        self._from_thread()

    def _from_thread(self) -> None:
        if self._loop is None or self._changed is None or self._pending.is_set():
            return
        self._pending.set()
        with contextlib.suppress(RuntimeError):  # loop closed at shutdown
            self._loop.call_soon_threadsafe(self._changed.set)

    def hello(self) -> str:
        boats = list(self.fleet.boats.items())
        history = {str(sid): [list(row) for row in boat.history] for sid, boat in boats}
        return HelloMessage(columns=HISTORY_COLUMNS, history=history, t=time.time(), stream_hz=self.stream_hz,
                            log_revision=self.log_revision, vehicles=self._vehicles()).model_dump_json()  # fmt: skip

    def frame(self) -> str:
        now = time.time()
        rows = {}
        for sid, boat in list(self.fleet.boats.items()):
            row = boat.sample(now)
            if row is not None:
                rows[str(sid)] = row
        return StateMessage(rows=rows, t=now, stream_hz=self.stream_hz, log_revision=self.log_revision,
                            vehicles=self._vehicles()).model_dump_json()  # fmt: skip

    def _vehicles(self) -> list[VehiclePublic]:
        return [VehiclePublic.model_validate(boat.view(self.stale_after_s))
                for _sid, boat in sorted(self.fleet.boats.items())]  # fmt: skip

    async def _run(self) -> None:
        assert self._changed is not None
        period, min_gap = 1.0 / self.stream_hz, 1.0 / MAX_PUSH_HZ
        last = 0.0
        while not self._stopping:
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._changed.wait(), timeout=max(0.0, period - (time.monotonic() - last)))
            self._changed.clear()
            self._pending.clear()
            gap = time.monotonic() - last
            if gap < min_gap:
                await asyncio.sleep(min_gap - gap)
            last = time.monotonic()
            try:
                text = self.frame()
            except Exception as exc:  # a boat closing under us: skip this frame, never end the broadcaster
                if repr(exc) != self._last_failure:  # said once per kind, not 25 times a second
                    self._last_failure = repr(exc)
                    _log.warning("live view: a frame could not be built, skipped: %r", exc)
                continue
            self._last_failure = None
            for client in list(self.clients):
                client.offer(text)
            self.frames_sent += 1
