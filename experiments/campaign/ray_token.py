"""What to tell the user when a Ray cluster refuses this machine's authentication token (Ray >= 2.61).

Ray reads the token from ``RAY_AUTH_TOKEN`` (the token itself), else the file ``RAY_AUTH_TOKEN_PATH`` names (an
error if it is missing or empty), else ``~/.ray/auth_token``; every node and every driver of a cluster must hold
the head's token, which ``ray get-auth-token`` prints on the head node. ``refused_message`` names which of these
this machine used and what to do, on one line.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

TOKEN_ENV = "RAY_AUTH_TOKEN"
TOKEN_PATH_ENV = "RAY_AUTH_TOKEN_PATH"
MODE_ENV = "RAY_AUTH_MODE"
DEFAULT_TOKEN = Path(".ray") / "auth_token"  # under the home directory
FIX = (f"run `ray get-auth-token` on the head node and put its output in ~/{DEFAULT_TOKEN} on this machine, "
       f"or in a file that {TOKEN_PATH_ENV} names")  # fmt: skip


def _has_text(path: Path) -> bool:
    try:
        return bool(path.read_text().strip())
    except OSError:
        return False


def token_source(environ: Mapping[str, str], home: Path) -> tuple[str, bool]:
    """Where Ray takes this machine's token from, and whether a token is there."""
    if environ.get(TOKEN_ENV):
        return f"the {TOKEN_ENV} variable", True
    if environ.get(TOKEN_PATH_ENV):
        path = Path(environ[TOKEN_PATH_ENV])
        return f"{path} ({TOKEN_PATH_ENV})", _has_text(path)
    path = home / DEFAULT_TOKEN
    return str(path), _has_text(path)


def refused_message(address: str | None, environ: Mapping[str, str], home: Path) -> str:
    """One line: why Ray refused the token (``address`` None: a local cluster) and what to do."""
    where, present = token_source(environ, home)
    if address is None:  # a local cluster makes ~/.ray/auth_token itself; only a named file that is not there fails
        return (f"Ray could not read its authentication token from {where}: put a token in that file, or unset "
                f"{TOKEN_PATH_ENV} (a local campaign then makes ~/{DEFAULT_TOKEN} itself)")  # fmt: skip
    if environ.get(MODE_ENV) == "disabled":
        return (f"the Ray cluster at {address} refused this machine, where {MODE_ENV}=disabled sends no token: unset "
                f"{MODE_ENV}, then {FIX}")  # fmt: skip
    if present:
        problem = f"the Ray cluster at {address} refused this machine's token, from {where}"
    else:
        problem = f"the Ray cluster at {address} needs its authentication token, and {where} has none"
    return (f"{problem}: {FIX} (a cluster started with {MODE_ENV}=disabled needs {MODE_ENV}=disabled here "
            f"too)")  # fmt: skip
