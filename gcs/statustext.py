"""STATUSTEXT lines made whole: MAVLink 2 splits a text longer than 50 characters into chunks that share a
non-zero ``id`` and count up in ``chunk_seq``; the last chunk is shorter than 50 characters (NUL-terminated).
ArduPilot sends long messages (pre-arm failures, refusals) that way. A text with ``id`` 0 is whole on its own.

Pure: messages in, whole lines out.
"""

from __future__ import annotations

from collections import OrderedDict

from gcs.connection import Message, text_field

#: characters in one STATUSTEXT.text
CHUNK_CHARS = 50


class StatusTextJoiner:
    """Feed every STATUSTEXT; ``feed`` returns the whole line once its last chunk is in, else None.

    Chunks are keyed by sender (system, component) and ``id`` and may arrive in any order; at most ``max_pending``
    unfinished texts are kept (the oldest is given up when a radio lost one of its chunks).
    """

    def __init__(self, max_pending: int = 16) -> None:
        self.max_pending = max_pending
        self._pending: OrderedDict[tuple[int, int, int], dict[int, str]] = OrderedDict()
        self._last: dict[tuple[int, int, int], int] = {}  # chunk_seq of the final (short) chunk, once seen

    def feed(self, msg: Message) -> str | None:
        text = text_field(msg.text)
        text_id = getattr(msg, "id", 0)
        if not text_id:
            return text
        key = (msg.get_srcSystem(), msg.get_srcComponent(), text_id)
        parts = self._pending.setdefault(key, {})
        seq = getattr(msg, "chunk_seq", 0)
        parts[seq] = text
        if len(text) < CHUNK_CHARS:
            self._last[key] = seq
        last = self._last.get(key)
        if last is not None and all(i in parts for i in range(last + 1)):  # whole, even if chunks came reordered
            del self._pending[key], self._last[key]
            return "".join(parts[i] for i in range(last + 1))
        while len(self._pending) > self.max_pending:  # a chunk lost on the radio: give the oldest text up
            oldest, _ = self._pending.popitem(last=False)
            self._last.pop(oldest, None)
        return None


__all__ = ["CHUNK_CHARS", "StatusTextJoiner"]
