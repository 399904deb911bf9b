"""``Content-Disposition`` for a download named by the user (a mission's name may be any text, Chinese included):
RFC 6266 with the name in RFC 5987's ``filename*=UTF-8''...`` and an ASCII ``filename="..."`` for old clients. HTTP
headers are Latin-1, so the name itself never goes in as it is."""

from __future__ import annotations

from urllib.parse import quote

_NAME_CHARS = 100  # of the name, before the suffix


def attachment(name: str, suffix: str, fallback: str = "download") -> str:
    """The header value for ``name.suffix``; ``fallback`` is the ASCII name when ``name`` has no ASCII letter or
    digit. Path separators, quotes and control characters become ``_``."""
    kept = "".join("_" if c in '/\\"' or not c.isprintable() else c for c in name.strip())[:_NAME_CHARS] or fallback
    ascii_name = "".join(c if (c.isascii() and c.isalnum()) or c in "-_" else "_" for c in kept)
    if not any(c.isascii() and c.isalnum() for c in ascii_name):
        ascii_name = fallback
    return f"attachment; filename=\"{ascii_name}.{suffix}\"; filename*=UTF-8''{quote(f'{kept}.{suffix}', safe='')}"
