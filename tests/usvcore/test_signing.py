"""usvcore.signing: key files (hex keys, passphrases as MAVProxy derives them, the broken files users make), the
signature-checking codec, new key files and their fingerprints."""

from __future__ import annotations

import hashlib
import io

import pytest
from MAVProxy.modules.mavproxy_signing import SigningModule
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from usvcore.signing import (
    KEY_FILE_MODE,
    KeyFileError,
    SigningCodec,
    fingerprint,
    key_from_passphrase,
    load_signing_key,
    parse_signing_key,
    signing_timestamp,
    write_new_key,
)

KEY_HEX = "00112233445566778899aabbccddeeff" * 2


def test_hex_key_file_gives_the_32_bytes(tmp_path):
    path = tmp_path / "key.txt"
    path.write_text(f"  {KEY_HEX.upper()}\r\n")
    assert load_signing_key(path) == bytes.fromhex(KEY_HEX)


def test_passphrase_file_gives_the_key_mavproxy_derives(tmp_path):
    path = tmp_path / "key.txt"
    path.write_text("shore station secret\n")
    mavproxy_key = SigningModule.passphrase_to_key(None, "shore station secret")
    assert load_signing_key(path) == mavproxy_key == hashlib.sha256(b"shore station secret").digest()


def test_short_hex_like_passphrase_is_a_passphrase():
    assert parse_signing_key("cafe1234") == key_from_passphrase("cafe1234")


def test_key_signs_and_a_peer_with_the_same_file_accepts(tmp_path):
    """The loaded key drives pymavlink's real MAVLink 2 signing: the peer accepts, a wrong key is refused."""
    path = tmp_path / "key.txt"
    path.write_text("boat-42\n")
    key = load_signing_key(path)
    sender = mavlink.MAVLink(io.BytesIO(), srcSystem=255, srcComponent=190)
    sender.signing.secret_key = key
    sender.signing.sign_outgoing = True
    sender.signing.link_id = 1
    sender.signing.timestamp = 1_000_000
    packet = sender.heartbeat_encode(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0).pack(sender)

    def receiver(secret: bytes) -> mavlink.MAVLink:
        peer = mavlink.MAVLink(io.BytesIO(), srcSystem=1, srcComponent=1)
        peer.robust_parsing = True
        peer.signing.secret_key = secret
        peer.signing.allow_unsigned_callback = lambda _mav, _msgid: False
        return peer

    accepted = receiver(load_signing_key(path)).parse_buffer(packet)
    assert [m.get_type() for m in accepted] == ["HEARTBEAT"]
    refused = receiver(key_from_passphrase("other")).parse_buffer(packet)
    assert [m.get_type() for m in refused or []] != ["HEARTBEAT"]


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("", "file is empty"),
        ("  \n\n", "file is empty"),
        ("first\nsecond\n", "holds 2 lines"),
        (KEY_HEX[:-2] + "\n", "hex key has 62 digits, a MAVLink 2 signing key needs 64"),
        (KEY_HEX + "ab\n", "hex key has 66 digits"),
        (KEY_HEX[:10] + "g" + KEY_HEX[11:], "non-hex character 'g' at column 11"),
    ],
)
def test_bad_key_files_name_the_file_and_the_problem(tmp_path, content, message):
    path = tmp_path / "bad.key"
    path.write_text(content)
    with pytest.raises(KeyFileError, match=message) as info:
        load_signing_key(path)
    assert str(path) in str(info.value) and info.value.source == str(path)
    assert isinstance(info.value, ValueError)


def test_missing_file_names_the_file(tmp_path):
    path = tmp_path / "nowhere.key"
    with pytest.raises(KeyFileError, match="signing key file not found") as info:
        load_signing_key(path)
    assert str(info.value).startswith(str(path))


def test_binary_and_oversized_files_are_refused(tmp_path):
    binary = tmp_path / "binary.key"
    binary.write_bytes(b"\xff\xfe\x00" * 10)
    with pytest.raises(KeyFileError, match="not UTF-8 text"):
        load_signing_key(binary)
    big = tmp_path / "big.key"
    big.write_text("x" * 10_000)
    with pytest.raises(KeyFileError, match="not a signing key file"):
        load_signing_key(big)


def _signed(key: bytes, timestamp: int, system: int = 1, link_id: int = 0) -> bytes:
    sender = mavlink.MAVLink(io.BytesIO(), srcSystem=system, srcComponent=1)
    sender.signing.secret_key, sender.signing.sign_outgoing = key, True
    sender.signing.link_id, sender.signing.timestamp = link_id, timestamp
    return bytes(sender.heartbeat_encode(mavlink.MAV_TYPE_SURFACE_BOAT, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0,
                                         0).pack(sender))  # fmt: skip


def _receiver(key: bytes, now: int) -> SigningCodec:
    codec = SigningCodec(io.BytesIO(), srcSystem=255, srcComponent=190)
    codec.robust_parsing = True
    codec.signing.secret_key, codec.signing.timestamp = key, now
    return codec


def _heartbeats(codec: mavlink.MAVLink, frame: bytes) -> int:
    return sum(m.get_type() == "HEARTBEAT" for m in codec.parse_buffer(frame) or [])


def test_replayed_and_unsigned_frames_are_refused():
    key = key_from_passphrase("boat-42")
    now = signing_timestamp(1.8e9)
    codec = _receiver(key, now)
    first = _signed(key, now + 10)
    assert _heartbeats(codec, first) == 1
    assert _heartbeats(codec, first) == 0, "the same frame again is a replay"
    assert _heartbeats(codec, _signed(key, now + 5)) == 0, "older than the stream's last frame"
    assert _heartbeats(codec, _signed(key, now + 11)) == 1
    unsigned = mavlink.MAVLink(io.BytesIO(), srcSystem=1, srcComponent=1)
    assert _heartbeats(codec, bytes(unsigned.heartbeat_encode(10, 3, 0, 0, 0).pack(unsigned))) == 0
    old_stream = _signed(key, now - 61 * 100_000, system=7)  # a recording over a minute old, of a stream not heard
    assert _heartbeats(codec, old_stream) == 0


def test_a_forged_frame_cannot_make_the_genuine_stream_look_replayed():
    """pymavlink moves a stream's timestamp before checking the signature, so one forged frame dated far in the
    future silences the genuine sender (its frames then look old); SigningCodec checks the signature first."""
    key = key_from_passphrase("boat-42")
    now = signing_timestamp(1.8e9)
    forged = _signed(key_from_passphrase("attacker"), 2**47)
    plain = mavlink.MAVLink(io.BytesIO(), srcSystem=255, srcComponent=190)
    plain.robust_parsing = True
    plain.signing.secret_key, plain.signing.timestamp = key, now
    plain.parse_buffer(forged)
    genuine = [m.get_type() for m in plain.parse_buffer(_signed(key, now + 1)) or []]
    assert "HEARTBEAT" not in genuine, "pymavlink's own codec refuses the genuine frame after the forged one"
    codec = _receiver(key, now)
    assert _heartbeats(codec, forged) == 0
    assert _heartbeats(codec, _signed(key, now + 1)) == 1


def test_a_new_key_file_is_0600_random_and_named_by_a_fingerprint(tmp_path):
    path = tmp_path / "state" / "mavlink-signing.key"
    key = write_new_key(path)
    assert oct(path.stat().st_mode & 0o777) == oct(KEY_FILE_MODE) == "0o600"
    assert load_signing_key(path) == key and len(key) == 32
    again = write_new_key(path)
    assert again != key and load_signing_key(path) == again and oct(path.stat().st_mode & 0o777) == "0o600"
    shown = fingerprint(again)
    assert len(shown) == 19 and shown != fingerprint(key) and again.hex()[:8] not in shown
    assert list(path.parent.iterdir()) == [path], "no temporary file left behind"
