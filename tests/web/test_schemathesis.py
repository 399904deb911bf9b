"""Property-based run against the app's own OpenAPI schema (schemathesis): generated requests, valid and not, to
every operation of a real ``python -m web`` process driving the simulator; no answer may be a server error (5xx
other than the documented 502/503/504 from the vehicle or its link)."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import closing
from pathlib import Path

import pytest
import schemathesis
from hypothesis import HealthCheck, given, settings

from sim.process import free_udp_port, start_sim
from tests.web.shore import login, start_shore, wait_for

#: answers the vehicle or its link may legitimately give (documented in web/errors.py), never a crash
VEHICLE_ANSWERS = {502, 503, 504}


@pytest.fixture(scope="module")
def api_schema(tmp_path_factory) -> Iterator:
    port = free_udp_port()
    db = Path(tmp_path_factory.mktemp("schemathesis")) / "shore.sqlite3"
    with start_sim([f"udpin:127.0.0.1:{port}"], speedup=5.0, home=(45.7745, 126.678)) as _sim, \
            start_shore(db, [f"udpout:127.0.0.1:{port}"]) as shore:  # fmt: skip
        with closing(login(shore.url)) as api:
            token = api.post("/api/auth/tokens", json={"name": "schemathesis"}).json()["token"]
            api.post("/api/missions", json={"name": "seed", "document": {"home": None, "waypoints": [
                {"lat": 45.775, "lon": 126.678, "speed_m_s": None}]}})  # fmt: skip
            wait_for(lambda: api.get("/api/vehicles").json() != [], 30.0, "the simulator")
        schema = schemathesis.openapi.from_url(f"{shore.url}/openapi.json")
        schema.config.headers = {"Authorization": f"Bearer {token}"}
        yield schema.exclude(method="DELETE", path_regex="/api/auth/tokens/").exclude(path="/api/auth/logout")
        assert shore.process.poll() is None, shore.output  # the app survived it all


def test_no_server_error(api_schema):
    """Every operation, 15 generated cases each (hypothesis strategies from the schema)."""
    auth = api_schema.config.headers["Authorization"]
    seen = []
    for result in api_schema.get_all_operations():
        operation = result.ok()
        seen.append(f"{operation.method.upper()} {operation.path}")

        @given(case=operation.as_strategy())
        @settings(max_examples=15, deadline=None, suppress_health_check=list(HealthCheck), database=None)
        def run(case) -> None:
            response = case.call(headers={"Authorization": auth}, timeout=30)
            assert response.status_code < 500 or response.status_code in VEHICLE_ANSWERS, (
                f"{case.method} {case.formatted_path} -> {response.status_code}: {response.text[:500]}"
            )
            if response.status_code >= 400:
                try:
                    body = response.json()
                except ValueError:
                    body = {}
                where = f"{case.method} {case.formatted_path}"
                assert isinstance(body, dict) and body.get("detail"), f"{where}: no detail: {response.text[:200]}"

        run()
    assert len(seen) >= 20, seen


def test_openapi_lists_every_resource():
    from web.app import create_app
    from web.settings import load_settings

    paths = create_app(load_settings(db=Path("unused.sqlite3"))).openapi()["paths"]
    for path in ("/api/missions", "/api/missions/{mission_id}", "/api/missions/import", "/api/vehicles",
                 "/api/vehicles/{system_id}/upload", "/api/vehicles/{system_id}/commands/{command}",
                 "/api/vehicles/{system_id}/estop", "/api/estop", "/api/commands", "/api/auth/login"):  # fmt: skip
        assert path in paths, path
