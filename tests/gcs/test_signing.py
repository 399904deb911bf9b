"""Signing key files: hex keys, passphrases (as MAVProxy derives them), and the broken files users make."""

from __future__ import annotations

import hashlib
import io

import pytest
from MAVProxy.modules.mavproxy_signing import SigningModule
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.errors import GcsError
from gcs.signing import SigningKeyError, key_from_passphrase, load_signing_key, parse_signing_key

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
    with pytest.raises(SigningKeyError, match=message) as info:
        load_signing_key(path)
    assert str(path) in str(info.value)
    assert isinstance(info.value, GcsError)


def test_missing_file_names_the_file(tmp_path):
    path = tmp_path / "nowhere.key"
    with pytest.raises(SigningKeyError, match="signing key file not found") as info:
        load_signing_key(path)
    assert str(info.value).startswith(str(path))


def test_binary_and_oversized_files_are_refused(tmp_path):
    binary = tmp_path / "binary.key"
    binary.write_bytes(b"\xff\xfe\x00" * 10)
    with pytest.raises(SigningKeyError, match="not UTF-8 text"):
        load_signing_key(binary)
    big = tmp_path / "big.key"
    big.write_text("x" * 10_000)
    with pytest.raises(SigningKeyError, match="not a signing key file"):
        load_signing_key(big)
