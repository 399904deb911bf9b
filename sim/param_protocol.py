"""The vehicle side of the MAVLink parameter protocol for the simulated flight controller: PARAM_REQUEST_LIST,
PARAM_REQUEST_READ and PARAM_SET over a ``sim.params.ParamStore``, answered with PARAM_VALUE (float-cast values,
index and count). No sockets here; messages go out through ``send(link, msg)`` (``link=None``: every link).

The list goes to the asking link in paced bursts (PARAM_LIST_BURST per PARAM_LIST_GAP_S wall) from ``tick``, as
ArduPilot streams it; refused sets answer with the unchanged value and a warning naming the parameter and range.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim.params import ParamRefused, ParamStore, param_id_text
from sim.statustext import Send

M = mavlink
PARAM_LIST_BURST = 10  # PARAM_VALUEs per link per PARAM_LIST_GAP_S of wall time while a list is streamed
PARAM_LIST_GAP_S = 0.01  # ~1000 values a wall second: the whole table in ~0.1 s without flooding a radio's buffer


@dataclass
class _ParamList:
    """How far the answer to one link's PARAM_REQUEST_LIST has got."""

    next_index: int = 0
    last_wall_s: float | None = None


class ParamProtocol:
    """Answers the parameter messages for ``params``.

    Parameters
    ----------
    params
        the parameter table.
    send
        ``send(link, msg)``; ``link=None`` sends on every link.
    wall
        wall clock in seconds (monotonic), for pacing the list.
    system_id
        our system id (a PARAM_REQUEST_LIST for another system is ignored).
    warn
        ``warn(text, link)``: a refusal, sent as a WARNING STATUSTEXT on the requester's link.
    """

    def __init__(
        self, params: ParamStore, *, send: Send, wall: Callable[[], float], system_id: int,
        warn: Callable[[str, int], None],
    ) -> None:  # fmt: skip
        self.params = params
        self._send = send
        self._wall = wall
        self._system_id = system_id
        self._warn = warn
        self._lists: dict[int, _ParamList] = {}  # link -> the PARAM_REQUEST_LIST answer still being sent

    def tick(self) -> None:
        """Send the next burst of every list being streamed whose gap has passed."""
        now = self._wall()
        for link, pending in list(self._lists.items()):
            if pending.last_wall_s is not None and now - pending.last_wall_s < PARAM_LIST_GAP_S:
                continue
            end = min(pending.next_index + PARAM_LIST_BURST, len(self.params))
            for index in range(pending.next_index, end):
                self._param_value(self.params.by_index(index).name, link)
            pending.next_index, pending.last_wall_s = end, now
            if end >= len(self.params):
                del self._lists[link]

    def on_request_list(self, link: int, msg: mavlink.MAVLink_message) -> None:
        """Stream the whole table to the requester's link, PARAM_LIST_BURST at a time from ``tick`` (as ArduPilot
        sends parameters as the link has room, not in one burst); a new request restarts it from index 0."""
        if msg.target_system not in (0, self._system_id):
            return
        self._lists[link] = _ParamList()
        self.tick()

    def on_request_read(self, link: int, msg: mavlink.MAVLink_message) -> None:
        try:
            if msg.param_index >= 0:
                name = self.params.by_index(msg.param_index).name
            else:
                name = self.params.definition(param_id_text(msg.param_id)).name
        except ParamRefused as exc:
            self._warn(f"Param read: {exc}", link)
            return
        self._param_value(name, link)

    def on_set(self, link: int, msg: mavlink.MAVLink_message) -> None:
        name = param_id_text(msg.param_id)
        try:
            self.params.set(name, msg.param_value)
        except ParamRefused as exc:
            self._warn(f"Param set refused: {exc}", link)
            if name in {d.name for _i, d, _v in self.params}:
                self._param_value(name, link)  # the unchanged value, so the GCS knows
            return
        self._param_value(name, None)  # every link learns the new value, as ArduPilot broadcasts it

    def _param_value(self, name: str, link: int | None) -> None:
        definition = self.params.definition(name)
        self._send(
            link,
            M.MAVLink_param_value_message(
                name.encode(), self.params[name], definition.mav_type, len(self.params), self.params.index_of(name)
            ),
        )


__all__ = ["PARAM_LIST_BURST", "PARAM_LIST_GAP_S", "ParamProtocol"]
