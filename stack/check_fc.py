"""``python -m stack check-fc``: read a flight controller's parameters over MAVLink and say what is wrong for this
deployment (the rules are ``stack.fc_rules``); with ``--setup-signing``, first install the deployment's MAVLink 2
signing key on it.

It connects as system ``PROBE_SYSTEM_ID`` (not a GCS id the FC watches), waits for the FC's HEARTBEAT, fetches
the whole parameter table with ``gcs.params.ParamClient`` (retries, missing indices re-requested) and prints one
line per finding, one of them whether the FC's frames are signed with the deployment's key. It signs what it sends
when the deployment has a key, and listens to unsigned frames too (an FC without a key does not sign). Exit 0:
nothing wrong; 1: an error found or the FC could not be read.
"""

from __future__ import annotations

import time
from collections.abc import Callable

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.connection import Connection
from gcs.errors import GcsError
from gcs.params import ParamClient
from stack.fc_rules import Expectations, Finding, check_params
from stack.parts import PROBE_SYSTEM_ID
from usvcore.signing import signing_timestamp

#: how many times SETUP_SIGNING is sent (ArduPilot answers it with nothing: the signed HEARTBEATs that follow are
#: the confirmation), and how long each wait for them is
SETUP_ATTEMPTS = 3
SETUP_CONFIRM_S = 3.0


class FcUnreadable(RuntimeError):
    """The flight controller could not be heard or its parameters not read; the message says which and where."""


def _open(url: str, signing_key: bytes | None) -> Connection:
    try:
        return Connection(url, source_system=PROBE_SYSTEM_ID, signing_key=signing_key, accept_unsigned=True)
    except (OSError, GcsError, ValueError) as exc:
        raise FcUnreadable(f"cannot open {url}: {exc}") from None


def _signed_heartbeat(conn: Connection, system_id: int, timeout_s: float) -> bool:
    """A HEARTBEAT of the FC whose signature our key checks arrives within ``timeout_s``."""
    found = conn.wait_for(lambda m: m.get_srcSystem() == system_id and m.get_srcComponent() == 1 and m.get_signed(),
                          timeout_s, types=["HEARTBEAT"])  # fmt: skip
    return found is not None


def read_params(url: str, system_id: int, timeout_s: float = 10.0,
                progress: Callable[[int, int], None] | None = None,
                signing_key: bytes | None = None) -> tuple[dict[str, float], bool]:  # fmt: skip
    """Every parameter of vehicle ``system_id`` reached through ``url``, by name, and whether its HEARTBEATs are
    signed with ``signing_key``."""
    conn = _open(url, signing_key)
    try:
        conn.wait_vehicle(system_id, timeout_s)
        signed = signing_key is not None and _signed_heartbeat(conn, system_id, 2.5)  # the FC beats at 1 Hz
        table = ParamClient(conn, system_id).fetch_all(progress)
    except GcsError as exc:
        raise FcUnreadable(f"{url}: {exc}") from None
    finally:
        conn.close()
    return {name: value.value for name, value in table.items()}, signed


def check_fc(url: str, expect: Expectations, timeout_s: float = 10.0, signing_key: bytes | None = None,
             key_fingerprint: str | None = None, signing_on: bool = False) -> list[Finding]:  # fmt: skip
    """The parameter rules' findings, and whether the FC signs with ``signing_key`` (``key_fingerprint``) when the
    deployment signs (``signing_on``)."""
    from stack.fc_rules import signing_finding

    params, signed = read_params(url, expect.system_id, timeout_s, signing_key=signing_key)
    findings = check_params(params, expect)
    findings.insert(0, signing_finding(signed, key_fingerprint if signing_key is not None else None, signing_on))
    return sorted(findings, key=lambda f: ("error", "warning", "ok").index(f.severity.value))


def setup_signing(url: str, system_id: int, key: bytes, old_keys: tuple[bytes, ...] = (),
                  timeout_s: float = 10.0) -> str:  # fmt: skip
    """Install ``key`` on the FC with SETUP_SIGNING and confirm it: its HEARTBEATs then carry signatures ``key``
    checks. The message is sent signed with each key the FC may hold: ``old_keys`` (the key a rotation replaced)
    and ``key`` (an FC with no key takes any frame). FcUnreadable if the FC is not heard or does not take the key
    (ArduPilot refuses it while armed). Returns what happened, in words."""
    conn = _open(url, key)
    try:
        try:
            conn.wait_vehicle(system_id, timeout_s)
        except GcsError as exc:
            raise FcUnreadable(f"{url}: {exc}") from None
        if _signed_heartbeat(conn, system_id, 2.5):
            return "the FC already signs with this key"
        beat = conn.last_heartbeat(system_id)
        if beat is not None and beat.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED:
            raise FcUnreadable(f"vehicle {system_id} is armed: ArduPilot takes a signing key only when disarmed")
        signing = conn.mav.signing
        for _ in range(SETUP_ATTEMPTS):
            for signer in (*old_keys, key):
                signing.secret_key = signer  # this one message signed as the FC may still expect
                stamp = signing_timestamp(time.time())
                conn.send(mavlink.MAVLink_setup_signing_message(system_id, 1, list(key), stamp))
            signing.secret_key = key
            if _signed_heartbeat(conn, system_id, SETUP_CONFIRM_S):
                return "the FC took the key: its HEARTBEATs are signed with it"
    finally:
        conn.close()
    raise FcUnreadable(f"vehicle {system_id} on {url} did not take the signing key: its HEARTBEATs are still not "
                       "signed with it (firmware without signing, or it holds a key this machine does not have)")


__all__ = ["FcUnreadable", "check_fc", "read_params", "setup_signing"]
