"""The live WebSocket's messages (``/api/live``), one model per message type; ``LiveMessage`` is their union,
told apart by ``type``. ``web.live.LiveHub`` builds every message through these models, so what a client receives
is what they declare.

A client gets, as JSON text frames:

- first a ``hello`` (``HelloMessage``): the history of every boat (``columns`` names each row's values, oldest
  row first, the last ``history_s``) and the state of every boat now;
- then ``state`` messages (``StateMessage``), at least ``stream_hz`` a second and at most
  ``web.live.MAX_PUSH_HZ``: the state of every boat and, per boat, the history row added since the previous message
  (a boat adds one at most ``web.fleet.HISTORY_HZ`` a second, so most messages carry rows for some boats only).

A slow client misses messages (it always gets the newest); the rows it missed come again only in the ``hello`` of
a new connection. Each boat's state is ``web.api.schemas.VehiclePublic``, as ``GET /api/vehicles`` answers it.
A number the producer makes as an integer (``rssi``, ``txbuf``) stays one (``Number``); a value not known is null.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, Field, TypeAdapter

from web.api.schemas import Number, VehiclePublic

#: one history row: the values ``HelloMessage.columns`` names, in that order (``web.live.HISTORY_COLUMNS``)
HistoryRow = list[Number | None]


class LiveStatePublic(BaseModel):
    """What every message carries: the fleet now."""

    t: float = Field(description="when the message was built, s since the epoch (the app's clock)")
    stream_hz: float = Field(description="the least rate of state messages (the stream_hz setting)")
    log_revision: int = Field(description="grows when the command log changed: the page reloads it then")
    vehicles: list[VehiclePublic] = Field(description="every boat heard, by system id")


class HelloMessage(LiveStatePublic):
    """The first message of a connection: the history of every boat, then the fleet now."""

    type: Literal["hello"] = "hello"
    columns: tuple[str, ...] = Field(description="the name of each value of a history row")
    history: dict[str, list[HistoryRow]] = Field(description="each boat's rows, oldest first, by system id")


class StateMessage(LiveStatePublic):
    """Every later message: the fleet now, and the history rows added since the previous message."""

    type: Literal["state"] = "state"
    rows: dict[str, HistoryRow] = Field(description="by system id: the boat's newest history row, if it added one")


LiveMessage = Annotated[HelloMessage | StateMessage, Field(discriminator="type")]
#: reads any message of the live WebSocket (``LIVE_MESSAGE.validate_json(text)``); its JSON schema documents them
LIVE_MESSAGE: TypeAdapter[HelloMessage | StateMessage] = TypeAdapter(LiveMessage)



def openapi_components() -> dict[str, Any]:
    """``LiveMessage`` and the models it names, as OpenAPI component schemas (the app adds them to its
    ``/openapi.json``: OpenAPI has no WebSocket operations, so the messages are described there by name)."""
    schema = LIVE_MESSAGE.json_schema(mode="serialization", ref_template="#/components/schemas/{model}")
    components = schema.pop("$defs")
    return {**components, "LiveMessage": schema}


__all__ = ["LIVE_MESSAGE", "HelloMessage", "HistoryRow", "LiveMessage", "LiveStatePublic", "StateMessage",
           "openapi_components"]
