"""Await a blocking call in a thread of its own: no thread pool (which could be full) stands in the way."""

from __future__ import annotations

import asyncio
import threading
from collections.abc import Callable
from typing import TypeVar

T = TypeVar("T")


async def in_own_thread(call: Callable[[], T], name: str) -> T:
    """Run ``call`` in a new daemon thread and await its result (or its exception)."""
    loop = asyncio.get_running_loop()
    future: asyncio.Future[T] = loop.create_future()

    def settle_ok(value: T) -> None:
        if not future.done():
            future.set_result(value)

    def settle_error(exc: BaseException) -> None:
        if not future.done():
            future.set_exception(exc)

    def run() -> None:
        try:
            value = call()
        except BaseException as exc:  # handed to the awaiting coroutine
            loop.call_soon_threadsafe(settle_error, exc)
        else:
            loop.call_soon_threadsafe(settle_ok, value)

    threading.Thread(target=run, daemon=True, name=name).start()
    return await future
