"""Run a command in a network namespace that has only loopback, so that Ray's traffic stays on 127.0.0.1.

Ray replaces 127.0.0.1 by the machine's interface address when it connects (docs/design/ray.md#loopback-only);
inside ``unshare --net`` there is no other interface. The namespace also gets its own process ids
(``--pid --fork --kill-child --mount-proc``): when the command ends or is killed, every process it left behind
(Ray's raylets, workers, stores) ends with it. Needs root (or unprivileged user namespaces) and util-linux.
"""

from __future__ import annotations

import shutil
from collections.abc import Sequence

UNSHARE = ("unshare", "--net", "--pid", "--fork", "--kill-child", "--mount-proc")


def loopback_command(argv: Sequence[str]) -> list[str]:
    """``argv`` wrapped to run inside a fresh loopback-only network namespace (``ip link set lo up`` first)."""
    return [*UNSHARE, "sh", "-c", 'ip link set lo up && exec "$@"', "sh", *argv]


def loopback_missing() -> str | None:
    """None if ``loopback_command`` can work here, else what is missing."""
    for tool in ("unshare", "ip"):
        if shutil.which(tool) is None:
            return f"{tool!r} is not installed (util-linux, iproute2)"
    return None
