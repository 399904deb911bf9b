"""A long STATUSTEXT as MAVLink 2 carries it (pure): 50-byte chunks sharing a non-zero id, numbered from 0 (the
``id`` / ``chunk_seq`` extensions), as ArduPilot sends it. A text that fits goes out alone with id 0. The simulated
flight controller and the companion send this way; ``gcs.statustext`` joins the chunks again."""

from __future__ import annotations

STATUSTEXT_CHUNK = 50  # bytes in one STATUSTEXT's text field


class TextChunker:
    """Splits texts into ``(id, chunk_seq, bytes)`` parts; the ids of chunked texts run 1..65535, then wrap."""

    def __init__(self) -> None:
        self._last_id = 0

    def parts(self, text: str) -> list[tuple[int, int, bytes]]:
        data = text.encode("utf-8", errors="replace")
        chunks = [data[i : i + STATUSTEXT_CHUNK] for i in range(0, max(len(data), 1), STATUSTEXT_CHUNK)]
        text_id = 0
        if len(chunks) > 1:
            self._last_id = self._last_id % 0xFFFF + 1
            text_id = self._last_id
        return [(text_id, seq, chunk) for seq, chunk in enumerate(chunks)]


__all__ = ["STATUSTEXT_CHUNK", "TextChunker"]
