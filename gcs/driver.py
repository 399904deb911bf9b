"""The one loop that runs a protocol state machine over a ``Connection`` (mission transfers, parameters).

A machine has ``start(now)``, ``on_message(msg, now)``, ``on_tick(now)`` and ``cancel(now)``, each returning the
messages to send, a ``running`` flag, a ``deadline`` (when ``on_tick`` next has work; None: no timer) and
optionally ``progress`` ((done, total) or None). ``drive`` subscribes before the first send (no answer can be
missed), wakes on every accepted message or at the deadline -- never a fixed sleep -- and, if the caller's
``progress`` callback raises or the user presses Ctrl-C, cancels the machine so the vehicle is not left waiting.
It holds no lock and sends each message with ``Connection.send``, so other senders (the emergency stop) are never
queued behind it.
"""

from __future__ import annotations

import contextlib
import queue
import threading
from collections.abc import Callable, Iterable
from typing import TYPE_CHECKING, Protocol

if TYPE_CHECKING:
    from gcs.connection import Connection, Message

#: longest sleep of the loop, so a cancel event is noticed promptly
MAX_WAIT_S = 0.05

ProgressCallback = Callable[[int, int], None]  # (done, total)


class Machine(Protocol):
    """What ``drive`` runs (the module docstring says what each member means)."""

    deadline: float | None

    @property
    def running(self) -> bool: ...

    def start(self, now: float) -> list[Message]: ...
    def on_message(self, msg: Message, now: float) -> list[Message]: ...
    def on_tick(self, now: float) -> list[Message]: ...
    def cancel(self, now: float) -> list[Message]: ...


def drive(
    conn: Connection,
    machine: Machine,
    *,
    types: Iterable[str],
    accept: Callable[[object], bool],
    clock: Callable[[], float],
    progress: ProgressCallback | None = None,
    cancel: threading.Event | None = None,
) -> None:
    """Run ``machine`` until it stops running; messages of ``types`` for which ``accept`` holds are fed to it."""
    inbox: queue.SimpleQueue[Message] = queue.SimpleQueue()

    def deliver(msg: Message) -> None:
        if accept(msg):
            inbox.put(msg)

    def send(messages: list[Message]) -> None:
        for msg in messages:
            conn.send(msg)

    unsubscribe = conn.subscribe(deliver, types=set(types))
    last_progress = None
    try:
        send(machine.start(clock()))
        while machine.running:
            if cancel is not None and cancel.is_set():
                send(machine.cancel(clock()))
                break
            wait = MAX_WAIT_S if machine.deadline is None else machine.deadline - clock()
            try:
                msg = inbox.get(timeout=min(max(wait, 0.0), MAX_WAIT_S))
            except queue.Empty:
                msg = None
            now = clock()
            out = machine.on_message(msg, now) if msg is not None else []
            out += machine.on_tick(now)
            send(out)
            current = getattr(machine, "progress", None)
            if progress is not None and current is not None and current != last_progress:
                last_progress = current
                progress(*current)
    except BaseException:
        # A progress callback that raised, or Ctrl-C: do not leave the vehicle waiting mid-transfer.
        with contextlib.suppress(Exception):
            send(machine.cancel(clock()))
        raise
    finally:
        unsubscribe()


__all__ = ["MAX_WAIT_S", "Machine", "ProgressCallback", "drive"]
