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

from pymavlink.dialects.v20 import ardupilotmega as mavlink

# the key-file half lives in usvcore.signing_key (no pymavlink: a CLI reads a key file without the dialect);
# re-exported here, so callers import either module
from usvcore.signing_key import (
    KEY_FILE_MODE,
    KEY_HEX_DIGITS,
    KEY_LENGTH_BYTES,
    MAX_KEY_FILE_BYTES,
    KeyFileError,
    fingerprint,
    key_from_passphrase,
    load_signing_key,
    parse_signing_key,
    write_new_key,
)

__all__ = [
    "KEY_FILE_MODE",
    "KEY_HEX_DIGITS",
    "KEY_LENGTH_BYTES",
    "MAX_KEY_FILE_BYTES",
    "KeyFileError",
    "fingerprint",
    "key_from_passphrase",
    "load_signing_key",
    "parse_signing_key",
    "write_new_key",
    "NEW_STREAM_WINDOW",
    "SIGNING_EPOCH_UNIX_S",
    "UNSIGNED_ALLOWED",
    "SigningCodec",
    "signing_timestamp",
]

#: MAVLink 2 signing timestamps count 10 us units from 2015-01-01 00:00:00 UTC
SIGNING_EPOCH_UNIX_S = 1420070400.0
#: a stream not heard before is accepted when its timestamp is at most this far behind ours (one minute, the spec's)
NEW_STREAM_WINDOW = 60 * 100_000
#: accepted unsigned even when signing is on, as ArduPilot does: a telemetry radio's own link report (it cannot sign)
UNSIGNED_ALLOWED = frozenset({mavlink.MAVLINK_MSG_ID_RADIO_STATUS, mavlink.MAVLINK_MSG_ID_RADIO})


def signing_timestamp(unix_time_s: float) -> int:
    """MAVLink 2 signing timestamp (10 us units since 2015-01-01) for a Unix time (0 before the epoch)."""
    return max(0, int((unix_time_s - SIGNING_EPOCH_UNIX_S) * 100_000))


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
