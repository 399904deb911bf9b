"""The shore app as a real process (``python -m web``), and Debian's Chromium driven by Playwright, for the tests."""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import NamedTuple

import httpx

from sim.process import free_tcp_port, free_udp_port, start_sim, wait_until
from usvcore.child_process import ChildProcess

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync"]  # fmt: skip
ADMIN_PASSWORD = "shore-test-password"
SCREENSHOTS = Path(__file__).resolve().parents[2] / "out" / "screenshots"


class ShoreProcess(ChildProcess):
    """A running ``python -m web``, leading a process group of its own with its stop process; ``url``, ``output``
    (stdout + stderr so far), ``kill()`` (SIGKILL to both; ``os.kill(shore.pid, ...)`` for the app alone)."""

    def __init__(self, process: subprocess.Popen[str], url: str) -> None:
        self.url = url
        self.stop_url = ""  # the emergency stop's own listener (the stop process's)
        super().__init__(process, group=True)


@contextlib.contextmanager
def start_shore(db: Path, vehicles: list[str], *, port: int | None = None, password: str | None = ADMIN_PASSWORD,
                extra: list[str] | None = None, ready_timeout_s: float = 60.0,
                fd_limit: tuple[int, int] | None = None,
                stop_port: int | None = None) -> Iterator[ShoreProcess]:  # fmt: skip
    """``fd_limit``: (soft, hard) RLIMIT_NOFILE for the app, as ``ulimit -n`` would set; ``stop_port``: the stop
    listener's (default: a free one)."""
    port = port or free_tcp_port()
    command = [sys.executable, "-m", "web", "--port", str(port), "--db", str(db)]
    for url in vehicles:
        command += ["--vehicle", url]
    command += extra or []
    env = {k: v for k, v in os.environ.items() if not k.startswith("USV_SHORE_")}
    env["PYTHONUNBUFFERED"] = "1"
    env["USV_SHORE_STOP_PORT"] = str(stop_port or free_tcp_port())  # the stop's own listener, on a port of its own
    if password is not None:
        env["USV_SHORE_ADMIN_PASSWORD"] = password

    def limit_fds() -> None:
        if fd_limit is not None:
            import resource

            resource.setrlimit(resource.RLIMIT_NOFILE, fd_limit)

    process = subprocess.Popen(command, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                               text=True, bufsize=1, env=env, preexec_fn=limit_fds if fd_limit else None,
                               start_new_session=True)  # fmt: skip
    shore = ShoreProcess(process, f"http://127.0.0.1:{port}")
    shore.stop_url = f"http://127.0.0.1:{env['USV_SHORE_STOP_PORT']}"

    def ready() -> bool:
        if process.poll() is not None:
            return True
        try:
            return httpx.get(f"{shore.url}/api/auth/status", timeout=2.0).status_code == 200
        except httpx.HTTPError:
            return False

    try:
        if not wait_until(ready, ready_timeout_s, 0.2) or process.poll() is not None:
            raise RuntimeError(f"{' '.join(command)} did not start: exit {process.poll()}\n{shore.output}")
        yield shore
    finally:
        shore.stop()


class Rig(NamedTuple):
    """``python -m sim`` with two links: ``shore`` (``python -m web``) on one, a scripted companion's on the other
    (``companion_port``, for ``tests.web.companion_peer``)."""

    shore: ShoreProcess
    companion_port: int


@contextlib.contextmanager
def start_rig(db: Path, *, home: tuple[float, float], speedup: float) -> Iterator[Rig]:
    """A simulator and a shore app on ``db`` for a module's tests to share (a ``scope="module"`` fixture)."""
    shore_port, companion_port = free_udp_port(), free_udp_port()
    links = [f"udpin:127.0.0.1:{shore_port}", f"udpin:127.0.0.1:{companion_port}"]
    with start_sim(links, speedup=speedup, home=home), start_shore(db, [f"udpout:127.0.0.1:{shore_port}"]) as shore:
        yield Rig(shore, companion_port)


#: collects the page's Content-Security-Policy violations in ``window.__violations`` (runs before the page's own code)
WATCH_CSP = ("window.__violations = []; document.addEventListener('securitypolicyviolation', "
             "(e) => window.__violations.push(e.violatedDirective + ' ' + e.blockedURI));")  # fmt: skip
LIVE = "window.shore.vehicles[1] && window.shore.vehicles[1].lat_deg !== null"


def sign_in(page, url: str | None, username: str = "admin", password: str = ADMIN_PASSWORD, *,
            watch_csp: bool = False, wait_live: bool = True) -> None:  # fmt: skip
    """Sign ``page`` in through the login form (``url`` None: the page is already open and shows it); then, with
    ``wait_live``, wait for boat 1's position over the WebSocket. ``watch_csp``: record CSP violations first."""
    if watch_csp:
        page.add_init_script(WATCH_CSP)
    if url is not None:
        page.goto(url)
    page.wait_for_selector("#login-form", state="visible")
    page.fill("#login-user", username)
    page.fill("#login-pass", password)
    page.click("#login-form button[type=submit]")
    if wait_live:  # polled with evaluate: wait_for_function compiles with eval, which the page's CSP bars
        wait_for(lambda: page.evaluate(LIVE), 60.0, "boat 1's position in the page")


def login(base_url: str, username: str = "admin", password: str = ADMIN_PASSWORD) -> httpx.Client:
    """An httpx client logged in by cookie, with the CSRF header set."""
    client = httpx.Client(base_url=base_url, timeout=30.0)
    r = client.post("/api/auth/login", json={"username": username, "password": password})
    r.raise_for_status()
    client.headers["X-CSRF-Token"] = r.json()["csrf_token"]
    return client


@contextlib.contextmanager
def chromium(count: int = 1, *, bypass_csp: bool = True) -> Iterator:
    """Playwright Chromium (Debian's, never downloaded), each with a fresh profile: yields one browser context, or a
    list of ``count`` of them (separate browsers: separate cookies, separate WebSockets).

    ``bypass_csp``: Playwright's ``wait_for_function`` compiles its predicate with eval, which the page's
    Content-Security-Policy forbids; the test of the policy itself (``test_limits``) runs with it in force."""
    from playwright.sync_api import sync_playwright

    with contextlib.ExitStack() as stack:
        pw = stack.enter_context(sync_playwright())
        contexts = []
        for _ in range(count):
            profile = stack.enter_context(tempfile.TemporaryDirectory(prefix="usv-chromium-"))
            context = pw.chromium.launch_persistent_context(
                profile, executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS,
                viewport={"width": 1400, "height": 900}, bypass_csp=bypass_csp,
            )  # fmt: skip
            stack.callback(context.close)
            contexts.append(context)
        yield contexts[0] if count == 1 else contexts


@contextlib.contextmanager
def launch_chromium() -> Iterator:
    """One headless Chromium (Debian's) until the block ends: a module's tests share it (the ``chromium_browser``
    fixture), each taking a fresh context of it with ``new_contexts``."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS)
        try:
            yield browser
        finally:
            browser.close()


@contextlib.contextmanager
def new_contexts(browser, count: int = 1, *, bypass_csp: bool = True) -> Iterator:
    """``count`` fresh contexts (each a profile of its own: its own cookies, storage and WebSockets), closed when the
    block ends: yields one, or a list of them; ``bypass_csp`` as for ``chromium``. The first is ``browser``'s, each
    other one's in a Chromium launched for it: two pages at once in one browser, one's input stalled for 30 s on a
    loaded machine."""
    with contextlib.ExitStack() as stack:
        browsers = [browser]
        for _ in range(count - 1):
            other = browser.browser_type.launch(executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS)
            stack.callback(other.close)
            browsers.append(other)
        contexts = []
        for each in browsers:
            context = each.new_context(viewport={"width": 1400, "height": 900}, bypass_csp=bypass_csp)
            stack.callback(context.close)
            contexts.append(context)
        yield contexts[0] if count == 1 else contexts


def wait_for(predicate, timeout_s: float, what: str, interval_s: float = 0.1) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(interval_s)
    if not predicate():
        raise AssertionError(f"timed out after {timeout_s:.0f} s waiting for {what}")
