"""A whole plan (mission, geofence, rally points) to and from a vehicle, as one action that is undone when it fails.

``upload_plan`` sends a .plan's three lists with ``MissionClient`` (the same lossy-link transfers as a mission, one
per MAV_MISSION_TYPE, each verified by reading it back): FENCE, then RALLY, then MISSION. Everything is built and
checked before the first message (a bad fence is refused naming the field, nothing sent). The vehicle's fence and
rally lists are read first; if a later list fails, the ones already replaced are put back, so the vehicle never holds
half a plan (the error says what it holds). A QGC WPL plan carries no fence or rally: only its mission is sent and the
vehicle's fence and rally points are left as they are.

``download_plan`` reads all three into a ``MissionPlan`` ready for ``save_mission``.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, replace
from pathlib import Path

from gcs.driver import ProgressCallback
from gcs.errors import MissionError, MissionRejected
from gcs.files.model import MissionFormat, MissionPlan
from gcs.mission_files import plan_from_items
from gcs.mission_protocol import FENCE, KEEPS_PREVIOUS, MISSION, RALLY
from gcs.mission_transfer import MissionClient, UploadReport
from usvcore.fence import Fence, FenceError, RallyPoint
from usvcore.fence_items import fence_from_items, fence_to_items, rally_from_items, rally_to_items
from usvcore.mission import MissionItem

LIST_NAMES = {MISSION: "mission", FENCE: "fence", RALLY: "rally points"}


@dataclass(frozen=True)
class PlanUploadReport:
    """One report per list sent (``fence`` / ``rally`` None when the plan carries none: a QGC WPL file)."""

    mission: UploadReport
    fence: UploadReport | None = None
    rally: UploadReport | None = None


def plan_lists(plan: MissionPlan) -> dict[int, list[MissionItem]]:
    """The lists a plan sends, by mission type (a .plan: all three; a QGC WPL file: the mission only).
    MissionRejected naming the list and field for a fence or rally list a vehicle could not use."""
    lists = {MISSION: list(plan.items)}
    if plan.format is MissionFormat.PLAN or plan.fence or plan.rally:
        try:
            lists[FENCE] = fence_to_items(plan.fence)
        except FenceError as exc:
            raise MissionRejected(f"geoFence.{exc}; nothing was sent", vehicle_state=KEEPS_PREVIOUS) from None
        try:
            lists[RALLY] = rally_to_items(plan.rally)
        except FenceError as exc:
            raise MissionRejected(f"rallyPoints.{exc}; nothing was sent", vehicle_state=KEEPS_PREVIOUS) from None
    return lists


def upload_plan(
    client: MissionClient,
    plan: MissionPlan,
    *,
    cancel: threading.Event | None = None,
    progress: ProgressCallback | None = None,
) -> PlanUploadReport:
    """Send ``plan``'s lists (FENCE, RALLY, MISSION), each verified; on a failure put back what was replaced.

    Raises the failing list's MissionError, its message starting with the list's name and saying what the vehicle
    now holds (its previous fence and rally points, or, if putting them back failed too, which list is new).
    ``progress`` follows the mission's items (the fence and rally lists are short)."""
    lists = plan_lists(plan)
    previous = {t: client.download(t, cancel=cancel) for t in (FENCE, RALLY) if t in lists}
    reports: dict[int, UploadReport] = {}
    for mission_type in (FENCE, RALLY, MISSION):
        if mission_type not in lists:
            continue
        try:
            reports[mission_type] = client.upload(lists[mission_type], mission_type, verify=True, cancel=cancel,
                                                  progress=progress if mission_type == MISSION else None)
        except MissionError as exc:
            replaced = [t for t in reports if t != MISSION]
            if mission_type != MISSION and exc.vehicle_state != KEEPS_PREVIOUS:
                replaced.append(mission_type)  # it may hold the new list (only the ACK was lost): put it back too
            held = _undo(client, replaced, previous)
            name = LIST_NAMES[mission_type]
            raise type(exc)(
                f"{name} upload failed: {exc.reason}",
                item_seq=exc.item_seq,
                result=exc.result,
                vehicle_state=f"{exc.vehicle_state}; {held}" if exc.vehicle_state else held,
            ) from exc
    return PlanUploadReport(reports[MISSION], reports.get(FENCE), reports.get(RALLY))


def _undo(client: MissionClient, replaced: list[int], previous: dict[int, list[MissionItem]]) -> str:
    """Put back the lists already replaced; what the vehicle then holds, in words."""
    if not replaced:
        return "its fence and rally points are unchanged"
    failed = []
    for mission_type in replaced:
        try:
            client.upload(previous[mission_type], mission_type, verify=True, check_items=False)
        except MissionError:
            failed.append(LIST_NAMES[mission_type])
    if failed:
        return f"putting back its previous {' and '.join(failed)} failed too: it holds the new {' and '.join(failed)}"
    return f"its previous {' and '.join(LIST_NAMES[t] for t in replaced)} were put back"


def download_plan(
    client: MissionClient, *, path: str | Path | None = None, cancel: threading.Event | None = None
) -> MissionPlan:
    """The vehicle's mission, fence and rally points as a .plan ``MissionPlan`` (the fence and rally lists are read
    only for a .plan ``path``, or when there is none). Raises MissionError, or FenceError naming the item of a fence
    the vehicle holds that cannot be used (a .plan could not carry it)."""
    items = client.download(MISSION, cancel=cancel)
    plan = plan_from_items(items, path=path)
    if plan.format is not MissionFormat.PLAN and path is not None:
        return plan
    fence, rally = read_fence_and_rally(client, cancel=cancel)
    return replace(plan, format=MissionFormat.PLAN, fence=fence, rally=rally)


def read_fence_and_rally(
    client: MissionClient, *, cancel: threading.Event | None = None
) -> tuple[Fence, tuple[RallyPoint, ...]]:
    """The vehicle's fence and rally points (MissionError; FenceError naming the item of a list that is unusable)."""
    fence = fence_from_items(client.download(FENCE, cancel=cancel))
    return fence, rally_from_items(client.download(RALLY, cancel=cancel))


__all__ = ["LIST_NAMES", "PlanUploadReport", "download_plan", "plan_lists", "read_fence_and_rally", "upload_plan"]
