"""STATUSTEXT as the simulated flight controller sends it: the severities and the split of a long text.

A long text goes out in chunks sharing an id (``usvcore.text_chunks``), as ArduPilot sends it.
"""

from __future__ import annotations

import enum
from collections.abc import Callable

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from usvcore.text_chunks import TextChunker

M = mavlink
Send = Callable[[int | None, mavlink.MAVLink_message], None]


class Severity(enum.IntEnum):
    EMERGENCY = M.MAV_SEVERITY_EMERGENCY
    CRITICAL = M.MAV_SEVERITY_CRITICAL
    ERROR = M.MAV_SEVERITY_ERROR
    WARNING = M.MAV_SEVERITY_WARNING
    NOTICE = M.MAV_SEVERITY_NOTICE
    INFO = M.MAV_SEVERITY_INFO


class StatusTextSender:
    """Sends texts through ``send(link, msg)`` (``link=None``: every link), numbering the chunked ones."""

    def __init__(self, send: Send) -> None:
        self._send = send
        self._chunker = TextChunker()

    def send(self, severity: Severity, text: str, link: int | None = None) -> None:
        """STATUSTEXT, split into 50-byte chunks with a shared id (MAVLink 2) when longer."""
        for text_id, seq, chunk in self._chunker.parts(text):
            self._send(link, M.MAVLink_statustext_message(int(severity), chunk, text_id, seq))


__all__ = ["Send", "Severity", "StatusTextSender"]
