"""MAVLink 2 signing key files: read by one set of rules on every side (the ground-control library, the
simulated flight controller, the launcher), made, and named by a fingerprint. Pure file and text handling: no
pymavlink, so a command line reports a bad key file without loading the MAVLink dialect (``usvcore.signing`` has
the codec and re-exports these names; the key file's format is described there)."""

from __future__ import annotations

import hashlib
import os
import secrets
import string
from pathlib import Path

KEY_LENGTH_BYTES = 32
KEY_HEX_DIGITS = 2 * KEY_LENGTH_BYTES
#: a key file is a line of text; anything larger is not a key file
MAX_KEY_FILE_BYTES = 4096
#: this many hex digits (and nothing else) reads as a mistyped key, not as a passphrase
_HEX_LOOKALIKE_DIGITS = 32
_HEX = frozenset(string.hexdigits)
#: the mode a key file is made with: the owner reads and writes it, nobody else
KEY_FILE_MODE = 0o600


class KeyFileError(ValueError):
    """A signing key file that cannot be used. The message names the file (``source``) and what is wrong
    (``reason``); ``gcs.errors.SigningKeyError`` is the ground-control library's kind of it."""

    def __init__(self, source: str, reason: str) -> None:
        self.source = str(source)
        self.reason = reason
        super().__init__(f"{self.source}: {reason}")


def key_from_passphrase(passphrase: str) -> bytes:
    """The 32-byte key for ``passphrase``: SHA-256 of its UTF-8 bytes (as MAVProxy's ``signing setup``)."""
    if not passphrase:
        raise ValueError("passphrase must not be empty")
    return hashlib.sha256(passphrase.encode("utf-8")).digest()


def parse_signing_key(text: str, source: str = "<string>") -> bytes:
    """The 32-byte key that ``text`` (a key file's contents) names; KeyFileError naming ``source`` if none."""
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    if not lines:
        raise KeyFileError(source, "file is empty: it must hold a 64-hex-digit key or a passphrase")
    if len(lines) > 1:
        raise KeyFileError(source, f"file holds {len(lines)} lines: it must hold one key or passphrase line")
    value = lines[0]
    hex_count = sum(ch in _HEX for ch in value)
    if hex_count == len(value):
        if len(value) == KEY_HEX_DIGITS:
            return bytes.fromhex(value)
        if len(value) >= _HEX_LOOKALIKE_DIGITS:
            raise KeyFileError(
                source, f"hex key has {len(value)} digits, a MAVLink 2 signing key needs {KEY_HEX_DIGITS}"
            )
    elif len(value) == KEY_HEX_DIGITS and hex_count >= KEY_HEX_DIGITS - 4:
        column, bad = next((i + 1, ch) for i, ch in enumerate(value) if ch not in _HEX)
        raise KeyFileError(source, f"hex key has a non-hex character {bad!r} at column {column}")
    return key_from_passphrase(value)


def load_signing_key(path: str | Path) -> bytes:
    """Read a key file (see module docstring) and return the 32-byte MAVLink 2 signing key.

    Raises KeyFileError naming the file if it is missing, unreadable, too large, not text, or holds no key.
    """
    path = Path(path)
    try:
        with path.open("rb") as f:
            data = f.read(MAX_KEY_FILE_BYTES + 1)
    except FileNotFoundError:
        raise KeyFileError(str(path), "signing key file not found") from None
    except OSError as exc:
        raise KeyFileError(str(path), f"cannot read signing key file: {exc.strerror or exc}") from exc
    if len(data) > MAX_KEY_FILE_BYTES:
        raise KeyFileError(str(path), f"file is over {MAX_KEY_FILE_BYTES} bytes: not a signing key file")
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise KeyFileError(str(path), f"file is not UTF-8 text (byte {exc.start})") from None
    return parse_signing_key(text, source=str(path))


def fingerprint(key: bytes) -> str:
    """A short name for ``key`` to show and compare (``3f2a-91c0-5b7e-d214``): 64 bits of its SHA-256, which
    tells keys apart and does not give the key away."""
    digest = hashlib.sha256(b"usv-mpc signing key fingerprint\0" + key).hexdigest()[:16]
    return "-".join(digest[i : i + 4] for i in range(0, 16, 4))


def write_new_key(path: str | Path) -> bytes:
    """Make a new random 32-byte key, write it to ``path`` as 64 hex digits (mode 0600, replacing what was there,
    atomically: a reader sees the old key or the new one) and return it."""
    path = Path(path)
    key = secrets.token_bytes(KEY_LENGTH_BYTES)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, KEY_FILE_MODE)  # never readable by others, not even briefly
    try:
        with os.fdopen(fd, "w", encoding="ascii") as f:
            f.write(key.hex() + "\n")
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, KEY_FILE_MODE)  # the umask may have taken bits away, never added: make it exact
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return key
