"""The link figures the page and the API show for one boat: ``gcs.link_quality`` as JSON, alarms and plot columns.

``link`` in a vehicle's view is ``{"state": "connected" | "lost" | "regained" | None, "loss_percent",
"latency_ms", "rssi", "remrssi", "noise", "remnoise", "txbuf", "rxerrors", "radio_age_s", "fade_margin_db",
"remote_fade_margin_db", "frames_received", "frames_lost", "streams", "gap"}`` (``streams``: the telemetry rates
asked for, ``gcs.stream_rates.StreamPlan``; ``gap``: the last time the link was lost, ``web.link_gap``), each null
when unknown (no RADIO_STATUS: not a
SiK link; no frame in the window: nothing to count).
"""

from __future__ import annotations

from typing import Any

from gcs.link_quality import LinkQuality
from gcs.stream_rates import StreamPlan

#: the history columns the link adds to each plot row (web.live.HISTORY_COLUMNS ends with them)
LINK_COLUMNS = ("loss_pct", "latency_ms", "rssi", "remrssi", "txbuf")


def link_view(state: str | None, q: LinkQuality, streams: StreamPlan, gap: dict[str, Any] | None) -> dict[str, Any]:
    return {"state": state, **q.to_dict(), "streams": streams.to_dict(), "gap": gap}


def link_alarms(q: LinkQuality, lost: bool) -> list[str]:
    """Warnings while the link still works (a lost link has its own alarm, and its old figures mean nothing)."""
    return [] if lost else q.warnings()


def link_row(q: LinkQuality) -> list[float | None]:
    return [q.loss_percent, q.latency_ms, q.rssi, q.remrssi, q.txbuf]


__all__ = ["LINK_COLUMNS", "link_alarms", "link_row", "link_view"]
