"""MAVLink 2 signing keys from a file.

A signing key is 32 bytes (MAVLink 2 message signing, SHA-256 based). The key file holds either

* the key itself as 64 hexadecimal characters (upper or lower case), or
* a passphrase, whose SHA-256 digest is the key -- what MAVProxy's ``signing setup PASSPHRASE`` does, so a
  vehicle set up with MAVProxy and this library agree on the key given the same passphrase.

Surrounding whitespace and the line end are ignored; the file must hold one line. Text that looks like a key
but is not one (hex digits of the wrong length, a 64-character key with a non-hex character) is refused rather
than silently taken as a passphrase, because a mistyped key would then give a different, valid-looking key.
"""

from __future__ import annotations

import hashlib
import string
from pathlib import Path

from gcs.errors import SigningKeyError  # defined with the family; importable from here as before

KEY_LENGTH_BYTES = 32
KEY_HEX_DIGITS = 2 * KEY_LENGTH_BYTES
#: a key file is a line of text; anything larger is not a key file
MAX_KEY_FILE_BYTES = 4096
#: this many hex digits (and nothing else) reads as a mistyped key, not as a passphrase
_HEX_LOOKALIKE_DIGITS = 32
_HEX = frozenset(string.hexdigits)


def key_from_passphrase(passphrase: str) -> bytes:
    """The 32-byte key for ``passphrase``: SHA-256 of its UTF-8 bytes (as MAVProxy's ``signing setup``)."""
    if not passphrase:
        raise ValueError("passphrase must not be empty")
    return hashlib.sha256(passphrase.encode("utf-8")).digest()


def parse_signing_key(text: str, source: str = "<string>") -> bytes:
    """The 32-byte key that ``text`` (a key file's contents) names; SigningKeyError naming ``source`` if none."""
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    if not lines:
        raise SigningKeyError(source, "file is empty: it must hold a 64-hex-digit key or a passphrase")
    if len(lines) > 1:
        raise SigningKeyError(source, f"file holds {len(lines)} lines: it must hold one key or passphrase line")
    value = lines[0]
    hex_count = sum(ch in _HEX for ch in value)
    if hex_count == len(value):
        if len(value) == KEY_HEX_DIGITS:
            return bytes.fromhex(value)
        if len(value) >= _HEX_LOOKALIKE_DIGITS:
            raise SigningKeyError(
                source, f"hex key has {len(value)} digits, a MAVLink 2 signing key needs {KEY_HEX_DIGITS}"
            )
    elif len(value) == KEY_HEX_DIGITS and hex_count >= KEY_HEX_DIGITS - 4:
        column, bad = next((i + 1, ch) for i, ch in enumerate(value) if ch not in _HEX)
        raise SigningKeyError(source, f"hex key has a non-hex character {bad!r} at column {column}")
    return key_from_passphrase(value)


def load_signing_key(path: str | Path) -> bytes:
    """Read a key file (see module docstring) and return the 32-byte MAVLink 2 signing key.

    Raises SigningKeyError naming the file if it is missing, unreadable, too large, not text, or holds no key.
    """
    path = Path(path)
    try:
        with path.open("rb") as f:
            data = f.read(MAX_KEY_FILE_BYTES + 1)
    except FileNotFoundError:
        raise SigningKeyError(str(path), "signing key file not found") from None
    except OSError as exc:
        raise SigningKeyError(str(path), f"cannot read signing key file: {exc.strerror or exc}") from exc
    if len(data) > MAX_KEY_FILE_BYTES:
        raise SigningKeyError(str(path), f"file is over {MAX_KEY_FILE_BYTES} bytes: not a signing key file")
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise SigningKeyError(str(path), f"file is not UTF-8 text (byte {exc.start})") from None
    return parse_signing_key(text, source=str(path))


__all__ = [
    "KEY_HEX_DIGITS",
    "KEY_LENGTH_BYTES",
    "SigningKeyError",
    "key_from_passphrase",
    "load_signing_key",
    "parse_signing_key",
]
