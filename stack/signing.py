"""The stack's MAVLink 2 signing key: made on first run, kept 0600 under the state directory, named by a fingerprint.

Every link the stack opens signs with this one key (``usvcore.signing`` reads and writes key files): the simulator is
given its path (``--signing-key``), so are the companion and the shore app; for a real flight controller
``python -m stack check-fc --setup-signing`` installs it with SETUP_SIGNING. The key is never printed, only its
fingerprint, so two machines can be checked to hold the same key by eye. ``stack.signing = false`` runs the links
unsigned, and every start says so (``UNSIGNED_WARNING``).
"""

from __future__ import annotations

import os
import stat
from dataclasses import dataclass
from pathlib import Path

from gcs.errors import SigningKeyError
from gcs.signing import load_signing_key
from stack.config import DeployConfig
from usvcore.signing_key import KEY_FILE_MODE, fingerprint, write_new_key

UNSIGNED_WARNING = "MAVLink links UNSIGNED: anyone on the radio can command the boat"


@dataclass(frozen=True)
class SigningState:
    """The key the parts are given: where it is, its fingerprint, and what this run did to it."""

    path: Path
    fingerprint: str
    made: bool = False  # made by this run (the first)
    tightened: bool = False  # its mode was looser than 0600 and was set to 0600

    def lines(self) -> list[str]:
        """What the launcher says about the key (never the key itself)."""
        lines = [f"MAVLink signing on, key {self.path} (fingerprint {self.fingerprint})"]
        if self.made:
            lines.append(f"made a new signing key {self.path} (mode 0600): a real flight controller needs it "
                         "installed once with `python -m stack check-fc --setup-signing`; copy the file to the "
                         "other machine of a two-machine deployment (the fingerprints must match)")  # fmt: skip
        if self.tightened:
            lines.append(f"signing key {self.path} was readable by others: its mode is now 0600")
        return lines


def _tighten(path: Path) -> bool:
    """Make ``path`` 0600 if it is looser; whether it was."""
    mode = stat.S_IMODE(path.stat().st_mode)
    if mode & ~KEY_FILE_MODE:
        os.chmod(path, KEY_FILE_MODE)
        return True
    return False


def prepare(config: DeployConfig, *, may_make: bool = True) -> SigningState | None:
    """The deployment's signing key, made on first use when ``may_make``; None when signing is off.

    SigningKeyError naming the file when it cannot be read, holds no key, or is missing and may not be made (the
    shore laptop of a two-machine deployment must get the boat's key, not invent its own)."""
    path = config.signing_key_path
    if path is None:
        return None
    if not path.exists():
        if not may_make:
            raise SigningKeyError(str(path), "signing key file not found: copy the boat's key file here (the "
                                  "fingerprints must match), or set stack.signing = false to run unsigned")  # fmt: skip
        try:
            key = write_new_key(path)
        except OSError as exc:
            where = f"{exc.filename}: " if exc.filename and str(exc.filename) != str(path) else ""
            why = f"cannot make the signing key file ({where}{exc.strerror or exc})"
            raise SigningKeyError(str(path), why) from None
        return SigningState(path, fingerprint(key), made=True)
    key = load_signing_key(path)
    try:
        tightened = _tighten(path)
    except OSError as exc:
        raise SigningKeyError(str(path), f"cannot set the key file's mode to 0600: {exc.strerror or exc}") from None
    return SigningState(path, fingerprint(key), tightened=tightened)


def rotate(config: DeployConfig) -> tuple[str | None, SigningState]:
    """A new key in place of the old (the old kept as ``KEY.previous``, 0600, for ``check-fc --setup-signing`` to
    reach a flight controller that still holds it): (old fingerprint or None, the new state)."""
    path = config.signing_key_path
    if path is None:
        raise SigningKeyError("stack.signing", "signing is off (stack.signing = false): there is no key to rotate")
    old = None
    if path.exists():
        old_key = load_signing_key(path)
        old = fingerprint(old_key)
        try:
            _copy_key(path, previous_path(path))
        except OSError as exc:
            raise SigningKeyError(str(path), f"cannot keep the old key: {exc.strerror or exc}") from None
    try:
        key = write_new_key(path)
    except OSError as exc:
        raise SigningKeyError(str(path), f"cannot write the new signing key: {exc.strerror or exc}") from None
    return old, SigningState(path, fingerprint(key), made=True)


class KeyWatch:
    """Tells when the key file at ``path`` holds another key than when last asked (``stack rotate-key`` ran)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._stat = self._stamp()
        self._fingerprint = fingerprint(load_signing_key(path))

    def _stamp(self) -> tuple[int, int, int] | None:
        try:
            st = self.path.stat()
        except OSError:
            return None
        return (st.st_ino, st.st_mtime_ns, st.st_size)

    def changed(self) -> SigningState | None:
        """The new key's state if the file now holds another key; None if not (or it cannot be read now)."""
        stamp = self._stamp()
        if stamp is None or stamp == self._stat:
            return None
        self._stat = stamp
        try:
            now = fingerprint(load_signing_key(self.path))
        except SigningKeyError:
            return None  # half-written by hand, or gone: keep the key the parts hold
        if now == self._fingerprint:
            return None
        self._fingerprint = now
        return SigningState(self.path, now)


def previous_path(path: Path) -> Path:
    """Where ``rotate`` keeps the key it replaced."""
    return path.with_name(path.name + ".previous")


def _copy_key(source: Path, target: Path) -> None:
    target.unlink(missing_ok=True)  # made afresh, so it is 0600 whatever an old copy's mode was
    fd = os.open(target, os.O_WRONLY | os.O_CREAT | os.O_EXCL, KEY_FILE_MODE)
    with os.fdopen(fd, "wb") as f:
        f.write(source.read_bytes())


__all__ = ["KeyWatch", "SigningState", "UNSIGNED_WARNING", "prepare", "previous_path", "rotate"]
