"""gcs.load_signing_key: the shared key-file rules (tests/usvcore/test_signing.py), with every refusal raised as the
library's SigningKeyError (a GcsError, and the KeyFileError the rules raise), the message and its cause unchanged."""

from __future__ import annotations

import pytest

import gcs
from gcs.errors import GcsError, SigningKeyError
from gcs.signing import load_signing_key
from usvcore import signing


def test_a_good_key_file_gives_the_same_key_as_the_shared_rules(tmp_path):
    path = tmp_path / "key.txt"
    path.write_text("boat-42\n")
    assert gcs.load_signing_key is load_signing_key
    assert load_signing_key(path) == signing.load_signing_key(path) == signing.key_from_passphrase("boat-42")


@pytest.mark.parametrize(
    ("content", "message"),
    [(None, "signing key file not found"), ("a\nb\n", "holds 2 lines"), ("ab" * 31, "hex key has 62 digits")],
)
def test_a_bad_key_file_is_a_gcs_error_with_the_shared_message(tmp_path, content, message):
    path = tmp_path / "bad.key"
    if content is not None:
        path.write_text(content)
    with pytest.raises(signing.KeyFileError) as shared:
        signing.load_signing_key(path)
    with pytest.raises(SigningKeyError, match=message) as info:
        load_signing_key(path)
    error = info.value
    assert isinstance(error, GcsError) and isinstance(error, signing.KeyFileError) and isinstance(error, ValueError)
    assert str(error) == str(shared.value) and (error.source, error.reason) == (str(path), shared.value.reason)


def test_an_unreadable_file_keeps_the_os_error_as_its_cause(tmp_path):
    with pytest.raises(SigningKeyError, match="cannot read signing key file") as info:
        load_signing_key(tmp_path)  # a directory: open() fails with an OSError other than "not found"
    assert isinstance(info.value.__cause__, OSError)
