"""The Public response models (``web.api.schemas``) describe the answers, they never drop or change them: each
producer's dict, through its model, comes out as the same JSON (every key, every value, an int still an int). The
parts a quiet simulator run does not fill (a radio's figures, a link gap) are built here; the whole vehicle view,
upload job and stop attempt of a live boat are checked in ``tests/web/test_api_vehicles.py``."""

from __future__ import annotations

from typing import Any

import pytest

from gcs.link_quality import LinkQuality
from gcs.stream_rates import StreamPlan
from tests.web.conftest import same_json
from usvcore.mission import MissionItem
from web.api.common import item_dict
from web.api.live_messages import openapi_components
from web.api.schemas import GapPublic, LinkPublic, MissionItemPublic
from web.link_gap import GapLog
from web.link_view import link_view


def a_gap() -> dict[str, Any]:
    log = GapLog()
    log.heartbeat("AUTO", True, 100.0)
    log.mission_current(3, 100.0)
    log.text("CRITICAL", "Failsafe: GCS heartbeat lost", 101.0)
    log.lost(105.0)
    log.regained(140.0)
    log.heartbeat("HOLD", True, 140.0)
    log.mission_current(4, 141.0)
    report = log.report(145.0)
    assert report is not None and report["texts"] and report["mission_current"]
    return report


@pytest.mark.parametrize("gap", [None, "gap"])
def test_the_link_with_a_radio_and_a_gap_keeps_every_figure(gap):
    quality = LinkQuality(loss_percent=2.34, latency_ms=88.06, rssi=180, remrssi=170, noise=40, remnoise=45,
                          txbuf=60, rxerrors=2, radio_age_s=0.4, frames_received=900, frames_lost=21,
                          rx_bytes_s=1234.5)  # fmt: skip
    view = link_view("regained", quality, StreamPlan({0: 2, 6: 5}, 812.4, 0.5, True), a_gap() if gap else None)
    assert isinstance(view["rx_bytes_s"], int) and view["fade_margin_db"] is not None
    same_json(LinkPublic, view)


def test_a_gap_keeps_every_field():
    same_json(GapPublic, a_gap())


def test_a_mission_item_keeps_its_numbers_and_a_nan_param_is_null():
    item = item_dict(MissionItem(seq=1, command=16, param1=float("nan"), x=45.5, y=126.25, z=3.0))
    assert item["param1"] is None
    same_json(MissionItemPublic, item)


def test_the_openapi_document_describes_the_live_messages(client):
    """OpenAPI has no WebSocket operations: the app's document carries the live messages as component schemas,
    the boat's state in them the very schema ``GET /api/vehicles`` answers with."""
    spec = client.get("/openapi.json").json()
    schemas = spec["components"]["schemas"]
    assert schemas["LiveMessage"]["discriminator"]["propertyName"] == "type"
    assert {ref["$ref"].rsplit("/", 1)[-1] for ref in schemas["LiveMessage"]["oneOf"]} == {"HelloMessage",
                                                                                             "StateMessage"}
    assert schemas["StateMessage"]["properties"]["vehicles"]["items"] == {"$ref": "#/components/schemas/VehiclePublic"}
    assert openapi_components()["VehiclePublic"] == schemas["VehiclePublic"]
    assert "/api/live" in spec["info"]["description"]


def test_every_json_answer_declares_a_public_model(client):
    """Each operation answering JSON names a response model of the app's (``...Public``), so /openapi.json
    describes every answer (the rest are files: a .tlog, GPX, CSV, a mission file)."""
    spec = client.get("/openapi.json").json()
    for path, operations in spec["paths"].items():
        for method, operation in operations.items():
            for status, answer in operation["responses"].items():
                schema = answer.get("content", {}).get("application/json", {}).get("schema")
                if not status.startswith("2") or schema is None:
                    continue
                ref = schema.get("$ref") or schema.get("items", {}).get("$ref", "")
                assert ref.endswith("Public"), f"{method.upper()} {path} {status}: {schema}"
