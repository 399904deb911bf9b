"""The password rule, checked wherever a password is set (first-run admin, the configured admin, a new user, a
reset): at least ``MIN_LENGTH`` characters, not containing the user name (case-insensitive; names of 3 characters
or more), at least ``MIN_DISTINCT`` different characters, not a run of digits, letters or keys ("123456789012",
"qwertyuiopas"), and not one of the 10,000 most common passwords, nor one of them with digits or symbols added
before or after ("Password123!" is "password"). The list ships in
``web/data/common_passwords.txt`` (from zxcvbn, MIT; see the .LICENSE beside it): nothing is fetched at run time.

Pure: ``problem(username, password)`` names the rule a password breaks, or None.
"""

from __future__ import annotations

import functools
import string
from importlib import resources

MIN_LENGTH = 12
MIN_DISTINCT = 5
_EDGES = string.digits + string.punctuation + string.whitespace
#: runs a password must not be a piece of (forwards or backwards, wrapping round): digits, the alphabet, keyboard
#: rows and columns
_SEQUENCES = ("0123456789", string.ascii_lowercase, "qwertyuiop", "asdfghjkl", "zxcvbnm", "qwertyuiopasdfghjklzxcvbnm",
              "1qaz2wsx3edc4rfv5tgb6yhn7ujm8ik9ol0p", "qazwsxedcrfvtgbyhnujmikolp", "1q2w3e4r5t6y7u8i9o0p")  # fmt: skip


@functools.cache
def common_passwords() -> frozenset[str]:
    text = resources.files("web").joinpath("data/common_passwords.txt").read_text(encoding="utf-8")
    return frozenset(line.strip() for line in text.splitlines() if line.strip() and not line.startswith("#"))


def problem(username: str, password: str) -> str | None:
    """The rule ``password`` breaks for ``username``, as a sentence starting with "password:", or None."""
    if len(password) < MIN_LENGTH:
        return f"password: too short: at least {MIN_LENGTH} characters (got {len(password)})"
    lowered = password.lower()
    if len(username) >= 3 and username.lower() in lowered:  # shorter names are in too many good passwords
        return f"password: must not contain the user name {username!r}"
    if len(set(lowered)) < MIN_DISTINCT:
        return f"password: too simple: at least {MIN_DISTINCT} different characters (got {len(set(lowered))})"
    if any(lowered in run for seq in _SEQUENCES for run in (seq * 3, seq[::-1] * 3)):
        return "password: a keyboard, digit or alphabet sequence: choose another"
    core = lowered.strip(_EDGES)
    common = common_passwords()
    if lowered in common or (core and core in common):
        return ("password: a common password (one of the 10,000 most used, or one of them with digits or symbols "
                "added): choose another")  # fmt: skip
    return None


__all__ = ["MIN_DISTINCT", "MIN_LENGTH", "common_passwords", "problem"]
