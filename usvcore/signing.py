"""MAVLink 2 signing keys from a file, and the signature-checking codec: shared by the ground-control library, the
simulated flight controller and the launcher, so every side reads a key file by the same rules.

A signing key is 32 bytes (MAVLink 2 message signing, SHA-256 based). The key file holds either

* the key itself as 64 hexadecimal characters (upper or lower case), or
* a passphrase, whose SHA-256 digest is the key -- what MAVProxy's ``signing setup PASSPHRASE`` does, so a
  vehicle set up with MAVProxy and this library agree on the key given the same passphrase.

Surrounding whitespace and the line end are ignored; the file must hold one line. Text that looks like a key
but is not one (hex digits of the wrong length, a 64-character key with a non-hex character) is refused rather
than silently taken as a passphrase, because a mistyped key would then give a different, valid-looking key.

``write_new_key`` makes a key file (32 random bytes as hex, mode 0600); ``fingerprint`` names a key in a few
characters that can be shown and compared (it does not reveal the key). ``SigningCodec`` is pymavlink's MAVLink 2
codec with the signature checked before a stream's timestamp is trusted (see its docstring).
"""

from __future__ import annotations

import hashlib
import hmac
import os
import secrets
import string
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as mavlink

KEY_LENGTH_BYTES = 32
KEY_HEX_DIGITS = 2 * KEY_LENGTH_BYTES
#: a key file is a line of text; anything larger is not a key file
MAX_KEY_FILE_BYTES = 4096
#: this many hex digits (and nothing else) reads as a mistyped key, not as a passphrase
_HEX_LOOKALIKE_DIGITS = 32
_HEX = frozenset(string.hexdigits)
#: MAVLink 2 signing timestamps count 10 us units from 2015-01-01 00:00:00 UTC
SIGNING_EPOCH_UNIX_S = 1420070400.0
#: a stream not heard before is accepted when its timestamp is at most this far behind ours (one minute, the spec's)
NEW_STREAM_WINDOW = 60 * 100_000
#: accepted unsigned even when signing is on, as ArduPilot does: a telemetry radio's own link report (it cannot sign)
UNSIGNED_ALLOWED = frozenset({mavlink.MAVLINK_MSG_ID_RADIO_STATUS, mavlink.MAVLINK_MSG_ID_RADIO})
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


def signing_timestamp(unix_time_s: float) -> int:
    """MAVLink 2 signing timestamp (10 us units since 2015-01-01) for a Unix time (0 before the epoch)."""
    return max(0, int((unix_time_s - SIGNING_EPOCH_UNIX_S) * 100_000))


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


class SigningCodec(mavlink.MAVLink):  # type: ignore[misc]  # pymavlink has no types: its codec is Any
    """pymavlink's MAVLink 2 codec, with incoming signatures checked as the signing spec says.

    pymavlink records a stream's timestamp before it checks the signature, so one forged frame (any signature)
    carrying a timestamp far in the future makes every later genuine frame of that (link id, system, component)
    stream look replayed: a stranger on the radio could silence the shore app's commands, the emergency stop
    included. Here the signature is checked first, and only a genuine frame moves the stream on. The rules are
    the spec's: a frame whose timestamp is not newer than the last one accepted on its stream is a replay; a
    stream not heard before must not be more than a minute behind our own timestamp. ``signing.stream_timestamps``
    may be one dict shared by several codecs (a flight controller's links), so a frame captured on one link is a
    replay on the others too.
    """

    def check_signature(self, msgbuf: bytearray, srcSystem: int, srcComponent: int) -> bool:
        signing = self.signing
        if signing.secret_key is None or len(msgbuf) < mavlink.MAVLINK_SIGNATURE_BLOCK_LEN + 12:
            return False
        expected = hashlib.sha256(signing.secret_key + bytes(msgbuf[:-6])).digest()[:6]
        if not hmac.compare_digest(expected, bytes(msgbuf[-6:])):
            return False
        low, high = self.mav_sign_unpacker.unpack(msgbuf[-12:-6])
        timestamp = low + (high << 32)
        stream = (msgbuf[-13], srcSystem, srcComponent)
        last = signing.stream_timestamps.get(stream)
        if last is not None and timestamp <= last:
            return False  # a replay (or a frame this stream already sent)
        if last is None and timestamp + NEW_STREAM_WINDOW < signing.timestamp:
            return False  # a new stream from the past: a recording
        signing.stream_timestamps[stream] = timestamp
        signing.timestamp = max(signing.timestamp, timestamp)  # what we send next is newer than anything accepted
        return True


__all__ = [
    "KEY_FILE_MODE",
    "KEY_HEX_DIGITS",
    "KEY_LENGTH_BYTES",
    "UNSIGNED_ALLOWED",
    "KeyFileError",
    "SigningCodec",
    "fingerprint",
    "key_from_passphrase",
    "load_signing_key",
    "parse_signing_key",
    "signing_timestamp",
    "write_new_key",
]
