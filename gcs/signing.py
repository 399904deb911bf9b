"""MAVLink 2 signing keys for the ground-control library. The rules for key files are ``usvcore.signing_key``'s and
the signature-checking codec is ``usvcore.signing``'s (shared with the simulator and the launcher); here the key-file
reader raises :class:`gcs.errors.SigningKeyError`, a ``GcsError``, as every error the library raises is
(``gcs.load_signing_key``).
"""

from __future__ import annotations

from pathlib import Path

from gcs.errors import SigningKeyError
from usvcore import signing_key as signing


def load_signing_key(path: str | Path) -> bytes:
    """Read a key file (``usvcore.signing``: 64 hex digits or a passphrase) and return the 32-byte MAVLink 2 signing
    key. Raises SigningKeyError naming the file if it is missing, unreadable, too large, not text, or holds no key."""
    try:
        return signing.load_signing_key(path)
    except signing.KeyFileError as exc:
        raise SigningKeyError(exc.source, exc.reason) from exc.__cause__


__all__ = ["load_signing_key"]
