"""Routing between the flight controller's links, as ArduPilot's ``MAVLink_routing`` does it (pure logic).

The router learns which (system, component) it has heard on which link and decides, for every message received,
whether the flight controller handles it and which other links it is forwarded to.
"""

from __future__ import annotations

from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink


@dataclass(frozen=True)
class RouteDecision:
    """What to do with one received message: handle it here, and/or forward it to these links."""

    local: bool
    forward_to: tuple[int, ...]


class Router:
    """Learns which (system, component) is behind which link and decides where a message goes.

    As ArduPilot: a message with no target, or target system 0, is handled here and forwarded to every other
    link on which some system has been seen; a message for a known (system, component) goes to its link(s)
    only; a message for our own system and component 0 (broadcast) or our component is handled here. Unlike
    ArduPilot, a message for another component of our system (the companion, 191) is never handled here even
    before that component has been heard: the flight controller must not answer for it. Nothing is sent back on
    the link it came from, and our own (system, component) is never learned.
    """

    def __init__(self, system_id: int, component_id: int = mavlink.MAV_COMP_ID_AUTOPILOT1) -> None:
        self.system_id = system_id
        self.component_id = component_id
        self._routes: dict[tuple[int, int], set[int]] = {}
        self._links_with_routes: set[int] = set()

    def learn(self, link: int, system: int, component: int) -> None:
        if system == 0 or (system, component) == (self.system_id, self.component_id):
            return
        self._routes.setdefault((system, component), set()).add(link)
        self._links_with_routes.add(link)

    def known(self) -> dict[tuple[int, int], frozenset[int]]:
        return {key: frozenset(links) for key, links in self._routes.items()}

    def route(self, link: int, msg: mavlink.MAVLink_message) -> RouteDecision:
        """Learn the sender of ``msg`` (received on ``link``) and decide where it goes."""
        self.learn(link, msg.get_srcSystem(), msg.get_srcComponent())
        target_system = getattr(msg, "target_system", 0)  # MANUAL_CONTROL's "target" is read as broadcast
        target_component = getattr(msg, "target_component", 0)
        if target_system == 0:
            others = tuple(sorted(self._links_with_routes - {link}))
            return RouteDecision(True, others)
        if target_system == self.system_id and target_component == self.component_id:
            return RouteDecision(True, ())
        local = target_system == self.system_id and target_component == 0  # our system, every component
        forward: set[int] = set()
        for (system, component), links in self._routes.items():
            if system == target_system and (target_component == 0 or component == target_component):
                forward |= links
        forward.discard(link)
        return RouteDecision(local, tuple(sorted(forward)))
