"""Take the README's screenshot of the shore app: ``PYTHONPATH=. python docs/screenshot.py`` writes
``docs/shore-app.png`` (and the same picture as ``out/screenshots/vehicle-view-mpc.png``).

It starts the whole stack the way the full-stack tests do (simulator with a 0.2 m/s cross current and waves at 5x,
the MPC companion, the shore app, on free loopback ports), uploads a square mission through the shore app's API,
engages the companion, logs in through the page in Debian's Chromium (Playwright, no browser download) and takes
the picture once the boat is on its second leg and the plots have grown.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

from tests.stack.full_stack import ADMIN, HOME, PASSWORD, Shore, deploy_config, first_run_token, running, square
from usvcore.geo import LocalFrame

OUT = Path(__file__).with_name("shore-app.png")
KEPT = Path(__file__).resolve().parents[1] / "out" / "screenshots" / "vehicle-view-mpc.png"
CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--no-first-run", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync"]  # fmt: skip


def main() -> int:
    from playwright.sync_api import sync_playwright

    frame = LocalFrame(*HOME)
    document = square(frame, 60.0, legs=4, start_m=(10.0, 0.0))
    with tempfile.TemporaryDirectory(prefix="usv-screenshot-") as state:
        config = deploy_config(Path(state), speedup=5.0)
        output: list[str] = []
        with running(config, echo=output.append), sync_playwright() as pw:
            shore = Shore(config.shore_url)
            shore.setup_admin(first_run_token("\n".join(output)))
            shore.save_and_upload("lake square", document)
            shore.engage()
            shore.wait_vehicle(lambda v: (v["mission_seq"] or 0) >= 3, 120.0, "second leg")
            browser = pw.chromium.launch(executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS)
            page = browser.new_page(viewport={"width": 1400, "height": 900}, bypass_csp=True)  # wait_for_function evals
            page.goto(config.shore_url)
            page.fill("#login-user", ADMIN)
            page.fill("#login-pass", PASSWORD)
            page.click("#login-form button[type=submit]")
            page.wait_for_function("window.shore.vehicles[1] && window.shore.vehicles[1].lat_deg !== null",
                                   timeout=60_000)  # fmt: skip
            time.sleep(8.0)  # the track and the plots grow
            page.screenshot(path=str(OUT))
            KEPT.parent.mkdir(parents=True, exist_ok=True)
            KEPT.write_bytes(OUT.read_bytes())
            browser.close()
            shore.close()
    print(f"wrote {OUT}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
