"""STATUSTEXT as the simulated flight controller sends it: the severities and the split of a long text.

A text longer than one message's 50 characters goes out in chunks sharing a non-zero id, numbered from 0
(MAVLink 2's ``id`` / ``chunk_seq`` extensions), as ArduPilot sends it.
"""

from __future__ import annotations

import enum
from collections.abc import Callable

from pymavlink.dialects.v20 import ardupilotmega as mavlink

M = mavlink
STATUSTEXT_CHUNK = 50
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
        self._text_id = 0  # id shared by the chunks of one long STATUSTEXT

    def send(self, severity: Severity, text: str, link: int | None = None) -> None:
        """STATUSTEXT, split into 50-character chunks with a shared id (MAVLink 2) when longer."""
        chunks = [text[i : i + STATUSTEXT_CHUNK] for i in range(0, max(len(text), 1), STATUSTEXT_CHUNK)]
        text_id = 0
        if len(chunks) > 1:
            self._text_id = self._text_id % 0xFFFF + 1
            text_id = self._text_id
        for seq, chunk in enumerate(chunks):
            self._send(link, M.MAVLink_statustext_message(int(severity), chunk.encode(), text_id, seq))


__all__ = ["STATUSTEXT_CHUNK", "Send", "Severity", "StatusTextSender"]
