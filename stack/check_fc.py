"""``python -m stack check-fc``: read a flight controller's parameters over MAVLink and say what is wrong for this
deployment (the rules are ``stack.fc_rules``).

It connects as system ``PROBE_SYSTEM_ID`` (not a GCS id the FC watches), waits for the FC's HEARTBEAT, fetches
the whole parameter table with ``gcs.params.ParamClient`` (retries, missing indices re-requested) and prints one
line per finding. Exit 0: nothing wrong; 1: an error found or the FC could not be read.
"""

from __future__ import annotations

from collections.abc import Callable

from gcs.connection import Connection
from gcs.errors import GcsError
from gcs.params import ParamClient
from stack.fc_rules import Expectations, Finding, check_params
from stack.parts import PROBE_SYSTEM_ID


class FcUnreadable(RuntimeError):
    """The flight controller could not be heard or its parameters not read; the message says which and where."""


def read_params(url: str, system_id: int, timeout_s: float = 10.0,
                progress: Callable[[int, int], None] | None = None) -> dict[str, float]:  # fmt: skip
    """Every parameter of vehicle ``system_id`` reached through ``url``, by name."""
    try:
        conn = Connection(url, source_system=PROBE_SYSTEM_ID)
    except (OSError, GcsError, ValueError) as exc:
        raise FcUnreadable(f"cannot open {url}: {exc}") from None
    try:
        conn.wait_vehicle(system_id, timeout_s)
        table = ParamClient(conn, system_id).fetch_all(progress)
    except GcsError as exc:
        raise FcUnreadable(f"{url}: {exc}") from None
    finally:
        conn.close()
    return {name: value.value for name, value in table.items()}


def check_fc(url: str, expect: Expectations, timeout_s: float = 10.0) -> list[Finding]:
    return check_params(read_params(url, expect.system_id, timeout_s), expect)


__all__ = ["FcUnreadable", "check_fc", "read_params"]
