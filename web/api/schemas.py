"""The "Public" models: what the vehicle endpoints answer, so the OpenAPI schema describes it (FastAPI's full-stack
template's naming; every JSON answer of the app has one, the other routers' beside their endpoints, the live
WebSocket's messages in ``web.api.live_messages``). They describe the answers, they do not shape them: each field
is one of the dict the producer makes (``web.fleet.BoatEntry.view``, ``UploadJob.to_dict``,
``web.stop.StopAttempt.to_dict``...), and ``tests/web/test_api_schemas.py`` checks, on a live boat, that a model
keeps every key and value of its dict. Numbers are ``float`` where the producer makes floats, ``int`` where it makes
integers (``int | float`` where either), so the JSON is the same before and after validation.
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, Field

from web.missions import MissionDocument

Number = int | float  # a figure the producer rounds (an int) or not (a float): kept as it came


class StatusTextPublic(BaseModel):
    """A STATUSTEXT line of the flight controller's (``gcs.state.StatusText``)."""

    severity: str
    text: str
    component: int
    age_s: float


class NamedValuePublic(BaseModel):
    value: float | None
    age_s: float


class CompanionTextPublic(BaseModel):
    at: float
    text: str


class CompanionPublic(BaseModel):
    """The MPC companion (component 191) as its HEARTBEAT, NAMED_VALUE_FLOATs and STATUSTEXTs show it."""

    present: bool
    heartbeat_age_s: float | None
    engaged: bool
    backend: str | None
    values: dict[str, NamedValuePublic]
    value_errors: dict[str, str] = Field(description="by name: why a value received was refused (its value is null)")
    last_text: str | None
    last_text_at: float | None
    texts: list[CompanionTextPublic]


class StreamsPublic(BaseModel):
    """The telemetry rates asked for (``gcs.stream_rates.StreamPlan``)."""

    rates_hz: dict[str, int]
    bytes_s: int
    level: float
    fits: bool


class VehicleFactsPublic(BaseModel):
    mode: str | None
    armed: bool | None
    mission_seq: int | None


class GapTextPublic(BaseModel):
    at: float
    severity: str
    text: str


class MissionCurrentPublic(BaseModel):
    at: float
    seq: int


class GapPublic(BaseModel):
    """The last time the link was lost (``web.link_gap``): what the boat did meanwhile."""

    started_at: float
    noticed_at: float
    ended_at: float | None
    duration_s: float
    open: bool
    settled: bool
    before: VehicleFactsPublic
    after: VehicleFactsPublic
    texts: list[GapTextPublic]
    mission_current: list[MissionCurrentPublic]
    resume_item: int | None


class LinkPublic(BaseModel):
    """The link's figures (``web.link_view``), each None when unknown."""

    state: Literal["connected", "lost", "regained"] | None
    loss_percent: float | None
    latency_ms: float | None
    rssi: int | None
    remrssi: int | None
    noise: int | None
    remnoise: int | None
    txbuf: int | None
    rxerrors: int | None
    radio_age_s: float | None
    frames_received: int
    frames_lost: int
    rx_bytes_s: Number | None
    fade_margin_db: float | None
    remote_fade_margin_db: float | None
    streams: StreamsPublic
    gap: GapPublic | None


class UploadJobPublic(BaseModel):
    """A mission upload, running or ended (``web.fleet.UploadJob``)."""

    id: int
    system_id: int
    mission_id: int
    version: int
    username: str
    total: int
    sent: int
    state: Literal["running", "done", "failed"]
    error: str | None
    started_at: float
    finished_at: float | None
    verified: bool | None
    elapsed_s: float | None


class ChecksPublic(BaseModel):
    """What the sanity checks measured (``web.mission_checks.Figures``)."""

    waypoints: int
    distance_from_vehicle_m: float | None
    longest_leg_m: float
    longest_leg_to: int
    total_length_m: float
    speeds_m_s: list[float]


class UploadStartedPublic(UploadJobPublic):
    """The upload just started, with the figures its checks measured."""

    checks: ChecksPublic


class StopAttemptPublic(BaseModel):
    """One press of EMERGENCY STOP on one vehicle (``web.stop.StopAttempt``); the stop listener answers the same."""

    id: int
    press_id: str
    system_id: int
    username: str
    role: str
    requested_at: float
    age_s: float
    acked: bool
    ack_latency_ms: float | None
    done: bool
    disarm_confirmed: bool | None
    confirm_latency_ms: float | None
    heartbeat_requests: int | None
    rearmed_at: float | None
    hold_accepted: bool | None
    ok: bool | None
    summary: str


class HeldSummaryPublic(BaseModel):
    """The mission the boat holds as last read from it, in short (``web.fleet.HeldMission.summary``)."""

    revision: int
    items: int | None
    read_at: float | None
    why: str
    error: str | None
    error_at: float | None
    fence_shapes: int | None = Field(description="the boat's fence polygons and circles; None: never read")
    rally_points: int | None = Field(description="the boat's rally points; None: never read")
    fence_error: str | None = Field(description="why its fence and rally points could not be read last time")


class FenceViewPublic(BaseModel):
    """The boat's geofence as one state (``gcs.fence_status.fence_view``): ``state`` unknown / none / disabled /
    inside / breached, from ``source`` (FENCE_STATUS or SYS_STATUS) ``age_s`` old, ``stale`` past stale_after_s;
    the latest FENCE_STATUS's breach figures (``breach_time_ms``: the vehicle's ms since boot)."""

    state: Literal["unknown", "none", "disabled", "inside", "breached"]
    stale: bool
    age_s: float | None
    source: Literal["FENCE_STATUS", "SYS_STATUS"] | None
    breach_count: int | None
    breach_type: str | None
    breach_time_ms: int | None


class VehiclePublic(BaseModel):
    """Everything the page shows about one boat (``web.fleet.BoatEntry.view``): ``gcs.state.VehicleState`` (each
    group with its ``*_age_s``) and the shore's own views of it."""

    system_id: int
    time_s: float
    link: LinkPublic
    mode: str | None
    armed: bool | None
    heartbeat_age_s: float | None
    lat_deg: float | None
    lon_deg: float | None
    alt_m: float | None
    position_age_s: float | None
    heading_deg: float | None
    heading_age_s: float | None
    speed_m_s: float | None
    speed_age_s: float | None
    battery_voltage_v: float | None
    battery_remaining_pct: int | None
    battery_age_s: float | None
    geofence_present: bool | None
    geofence_enabled: bool | None
    geofence_healthy: bool | None
    geofence_age_s: float | None
    fence_breached: bool | None
    fence_breach_count: int | None
    fence_breach_type: str | None
    fence_breach_time_ms: int | None
    fence_age_s: float | None
    gps_fix: str | None
    satellites: int | None
    gps_age_s: float | None
    mission_seq: int | None
    mission_age_s: float | None
    cross_track_error_m: float | None
    wp_dist_m: float | None
    nav_age_s: float | None
    messages: list[StatusTextPublic]
    invalid: list[str]
    companion: CompanionPublic
    rudder_pct: float | None
    rudder_age_s: float | None
    rx_wall: float | None
    alarms: list[str]
    upload: UploadJobPublic | None
    estop: StopAttemptPublic | None
    mission_busy: bool
    mission_held: HeldSummaryPublic
    fence: FenceViewPublic
    signed: bool


class MissionItemPublic(BaseModel):
    """One MISSION_ITEM_INT as the boat holds it (``usvcore.mission.MissionItem``; a NaN param as None)."""

    seq: int
    command: int
    frame: int
    current: int
    autocontinue: int
    param1: float | None
    param2: float | None
    param3: float | None
    param4: float | None
    x: float | None
    y: float | None
    z: float | None
    mission_type: int


class VehicleMissionPublic(BaseModel):
    """What the boat holds, read from it now: its items (item 0 its home) and as an editor document."""

    items: list[MissionItemPublic]
    document: MissionDocument
    warnings: list[str]


class HeldMissionPublic(BaseModel):
    """The held copy: ``items`` (and ``document``, ``checks``) None when it could never be read."""

    revision: int
    items: list[MissionItemPublic] | None
    read_at: float | None
    why: str
    error: str | None
    error_at: float | None
    fence_shapes: int | None
    rally_points: int | None
    fence_error: str | None
    document: MissionDocument | None = Field(description="the mission with the boat's fence and rally points")
    warnings: list[str]
    checks: ChecksPublic | None


class MissionComparePublic(BaseModel):
    match: bool
    mission_id: int
    version: int
    vehicle_items: int
    mission_items: int
    differences: list[str]


class CommandAnswerPublic(BaseModel):
    """A command's (or sequence's) answer: each step's, joined by "; "."""

    command: str
    ok: bool
    answer: str
    latency_ms: float | None
