"""``python -m stack boat logs push``: send the companion's engagement logs to the shore app (POST /api/companion-logs).

Every ``engagement-*.csv`` of the companion's log directory (and its ``.json`` sidecar) not yet uploaded is checked
with the companion's own rules (``usvcore.engagement_log``) and sent with an API token. What was sent is remembered
in ``.shore-uploads.json`` in that directory (file name -> size and SHA-256 of what the shore accepted): a file that
grew since (the companion was still writing it) is sent again, the shore keeping the longer copy. A bad file is
named and skipped, the others still go; no shore app or a refused token stops at once. Every request is bounded by
``timeout_s``. Exit 0 when all were sent (or nothing was new), 1 otherwise.
"""

from __future__ import annotations

import hashlib
import json
import os
import secrets
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from usvcore.engagement_log import frame_of, parse_log, parse_meta, route_of

INDEX = ".shore-uploads.json"
PATTERN = "engagement-*.csv"
TOKEN_ENV = "USV_SHORE_TOKEN"


class PushStopped(Exception):
    """Nothing more can be sent (no shore app, a refused token): the message says which and why."""


@dataclass(frozen=True)
class Outcome:
    sent: int
    already: int
    failed: int


def _digest(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def load_index(log_dir: Path, say: Callable[[str], None]) -> dict[str, Any]:
    path = log_dir / INDEX
    try:
        index = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return {}
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        say(f"warning: {path}: unreadable ({exc}); sending every log again (the shore keeps one copy of each)")
        return {}
    return index if isinstance(index, dict) else {}


def _save_index(log_dir: Path, index: dict[str, Any]) -> None:
    path = log_dir / INDEX
    tmp = path.with_name(f".{INDEX}.part")
    tmp.write_text(json.dumps(index, indent=1, sort_keys=True) + "\n", encoding="utf-8")
    os.replace(tmp, path)


def multipart(parts: list[tuple[str, str, bytes, str]]) -> tuple[bytes, str]:
    """(field, file name, content, type) parts as a multipart/form-data body and its Content-Type."""
    boundary = f"usv-{secrets.token_hex(16)}"
    body = bytearray()
    for field, filename, content, kind in parts:
        body += (f'--{boundary}\r\nContent-Disposition: form-data; name="{field}"; filename="{filename}"\r\n'
                 f"Content-Type: {kind}\r\n\r\n").encode()  # fmt: skip
        body += content + b"\r\n"
    body += f"--{boundary}--\r\n".encode()
    return bytes(body), f"multipart/form-data; boundary={boundary}"


def _check(csv_path: Path, data: bytes, meta: bytes | None) -> None:
    """The companion's own checks (ValueError naming the file and line), before anything is sent."""
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{csv_path}: not UTF-8 text (byte {exc.start})") from None
    parse_log(text, str(csv_path))
    if meta is not None:
        source = str(csv_path.with_suffix(".json"))
        try:
            doc = parse_meta(meta.decode("utf-8"), source)
        except UnicodeDecodeError as exc:
            raise ValueError(f"{source}: not UTF-8 text (byte {exc.start})") from None
        route_of(doc, source)
        frame_of(doc, source)


def _send(url: str, token: str, body: bytes, kind: str, timeout_s: float) -> tuple[int, str]:
    import urllib.error  # here, not at the top: http.client and email cost `python -m stack --help` 30-90 ms
    import urllib.request

    request = urllib.request.Request(url, data=body, method="POST", headers={
        "Authorization": f"Bearer {token}", "Content-Type": kind, "Accept": "application/json"})  # fmt: skip
    try:
        with urllib.request.urlopen(request, timeout=timeout_s) as answer:
            return answer.status, answer.read().decode("utf-8", "replace")
    except urllib.error.HTTPError as exc:
        text = exc.read().decode("utf-8", "replace")
        try:
            detail = json.loads(text).get("detail", text)
        except (json.JSONDecodeError, AttributeError):
            detail = text
        return exc.code, str(detail)
    except (urllib.error.URLError, TimeoutError, ConnectionError) as exc:
        reason = getattr(exc, "reason", exc)
        if isinstance(reason, ConnectionResetError | BrokenPipeError):  # it answered, then cut the body off
            return 0, (f"it closed the connection while the {len(body)} bytes went in (over its "
                       "max_companion_log_bytes?)")  # fmt: skip
        raise PushStopped(f"no shore app answering at {url}: {reason} (is it running? --shore URL)") from None


def push(log_dir: Path, shore_url: str, token: str, system_id: int, timeout_s: float,
         say: Callable[[str], None]) -> Outcome:  # fmt: skip
    """Send every log not yet sent; PushStopped when nothing more can be."""
    url = f"{shore_url.rstrip('/')}/api/companion-logs?system_id={system_id}"
    if not log_dir.is_dir():
        say(f"no companion logs: {log_dir} does not exist")
        return Outcome(0, 0, 0)
    index = load_index(log_dir, say)
    sent = already = failed = 0
    for csv_path in sorted(log_dir.glob(PATTERN)):
        try:
            data = csv_path.read_bytes()
            meta_path = csv_path.with_suffix(".json")
            meta = meta_path.read_bytes() if meta_path.exists() else None
        except OSError as exc:
            say(f"error: {csv_path}: cannot read: {exc.strerror or exc}")
            failed += 1
            continue
        mark = {"bytes": len(data), "sha256": _digest(data), "sidecar": None if meta is None else _digest(meta)}
        if index.get(csv_path.name) == mark:
            continue
        try:
            _check(csv_path, data, meta)
        except ValueError as exc:
            say(f"error: {exc}: not sent")
            failed += 1
            continue
        parts = [("csv", csv_path.name, data, "text/csv")]
        if meta is not None:
            parts.append(("sidecar", meta_path.name, meta, "application/json"))
        body, kind = multipart(parts)
        status, text = _send(url, token, body, kind, timeout_s)
        if status in (401, 403):
            raise PushStopped(f"the shore app at {shore_url} refused the token ({status}: {text}): make one as an "
                              "operator in the page (API tokens) and pass --token")  # fmt: skip
        if status not in (200, 201):
            say(f"error: {csv_path}: the shore app refused it ({status}: {text})")
            failed += 1
            continue
        index[csv_path.name] = mark
        _save_index(log_dir, index)
        if status == 201:
            sent += 1
            say(f"sent {csv_path.name} ({len(data)} bytes)")
        else:
            already += 1
            say(f"{csv_path.name}: the shore app had it already")
    return Outcome(sent, already, failed)


__all__ = ["INDEX", "TOKEN_ENV", "Outcome", "PushStopped", "load_index", "multipart", "push"]
