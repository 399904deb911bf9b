"""Draw the architecture picture of the README: ``python docs/architecture.py`` writes ``docs/architecture.svg``.

Plain SVG written by hand (no Graphviz or other tool to install): the processes ``python -m stack`` starts, the
machines they run on, the MAVLink links between them and the libraries each one is built from.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import escape

OUT = Path(__file__).with_name("architecture.svg")
FONT = "font-family='DejaVu Sans, Helvetica, Arial, sans-serif'"


@dataclass(frozen=True)
class Box:
    x: float
    y: float
    w: float
    h: float
    title: str
    lines: tuple[str, ...] = ()
    fill: str = "#ffffff"

    @property
    def cx(self) -> float:
        return self.x + self.w / 2

    @property
    def cy(self) -> float:
        return self.y + self.h / 2

    def svg(self) -> str:
        parts = [f"<rect x='{self.x}' y='{self.y}' width='{self.w}' height='{self.h}' rx='8' fill='{self.fill}' "
                 "stroke='#1f2d3d' stroke-width='1.5'/>",
                 _text(self.cx, self.y + 22, self.title, size=15, bold=True)]  # fmt: skip
        for i, line in enumerate(self.lines):
            parts.append(_text(self.cx, self.y + 42 + 16 * i, line, size=12))
        return "\n".join(parts)


def _text(x: float, y: float, text: str, *, size: int = 12, bold: bool = False, anchor: str = "middle",
          color: str = "#1f2d3d", italic: bool = False) -> str:  # fmt: skip
    weight = " font-weight='bold'" if bold else ""
    style = " font-style='italic'" if italic else ""
    return (f"<text x='{x}' y='{y}' {FONT} font-size='{size}' text-anchor='{anchor}' fill='{color}'{weight}{style}>"
            f"{escape(text)}</text>")  # fmt: skip


def _region(x: float, y: float, w: float, h: float, label: str, command: str) -> str:
    return "\n".join([
        f"<rect x='{x}' y='{y}' width='{w}' height='{h}' rx='12' fill='#f4f7fa' stroke='#8a9bb0' "
        "stroke-dasharray='6 4' stroke-width='1.2'/>",
        _text(x + 12, y + 20, label, size=13, bold=True, anchor="start", color="#44556a"),
        _text(x + 12, y + 37, command, size=12, anchor="start", color="#44556a", italic=True),
    ])  # fmt: skip


def _arrow(x1: float, y1: float, x2: float, y2: float, labels: tuple[str, ...] = (), *, both: bool = False,
           dx: float = 0.0, dy: float = 0.0, color: str = "#1f2d3d", anchor: str = "middle") -> str:  # fmt: skip
    start = " marker-start='url(#head)'" if both else ""
    parts = [f"<line x1='{x1}' y1='{y1}' x2='{x2}' y2='{y2}' stroke='{color}' stroke-width='1.8' "
             f"marker-end='url(#head)'{start}/>"]  # fmt: skip
    mx, my = (x1 + x2) / 2 + dx, (y1 + y2) / 2 + dy
    for i, label in enumerate(labels):
        parts.append(_text(mx, my + 15 * i, label, size=11, color="#2b4a6f", anchor=anchor))
    return "\n".join(parts)


def draw() -> str:
    width, height = 1000, 680
    browser = Box(50, 115, 280, 70, "browser", ("laptop or tablet, works offline",), "#fff8e6")
    shore = Box(50, 275, 280, 120, "shore app  (web/)", ("FastAPI; SQLite: missions, command log",
                                                         "login, live view, EMERGENCY STOP", "built on gcs/"),
                "#e8f1fb")  # fmt: skip
    fc = Box(640, 275, 300, 120, "flight controller", ("ArduPilot Rover (boat)", "or the bundled simulator (sim/)",
                                                        "modes, mission, failsafes, routing"), "#eaf6ec")  # fmt: skip
    companion = Box(640, 500, 300, 110, "companion  (autopilot/companion/)", ("estimator + disturbance observer",
                                                                             "+ MPC, built on autopilot/ and gcs/",
                                                                             "MAVLink component 191"),
                    "#fdeceb")  # fmt: skip
    boat = Box(640, 115, 300, 70, "boat", ("rudder + thrust  (sim: Nomoto / 3-DOF)",), "#f3f3f3")
    parts = [
        f"<svg xmlns='http://www.w3.org/2000/svg' width='{width}' height='{height}' viewBox='0 0 {width} {height}'>",
        "<defs><marker id='head' viewBox='0 0 10 10' refX='9' refY='5' markerWidth='8' markerHeight='8' "
        "orient='auto-start-reverse'><path d='M0,0 L10,5 L0,10 z' fill='#1f2d3d'/></marker></defs>",
        f"<rect width='{width}' height='{height}' fill='#ffffff'/>",
        _text(width / 2, 30, "usv-mpc: the processes python -m stack (make run) starts, and their links", size=17,
              bold=True),
        _region(30, 55, 320, 580, "shore side", "python -m stack shore"),
        _region(610, 55, 360, 580, "boat side", "python -m stack boat"),
        browser.svg(), shore.svg(), fc.svg(), companion.svg(), boat.svg(),
        _arrow(browser.cx, browser.y + browser.h, shore.cx, shore.y, ("HTTP + WebSocket",), both=True, dx=70),
        _arrow(shore.x + shore.w, shore.cy - 20, fc.x, fc.cy - 20,
               ("MAVLink over the telemetry radio (UDP or serial)",), both=True, dy=-12),
        *[_text((shore.x + shore.w + fc.x) / 2, shore.cy + 12 + 15 * i, line, size=11, color="#2b4a6f")
          for i, line in enumerate(("mission upload, modes, arm,", "MISSION_START to component 191,",
                                    "EMERGENCY STOP straight to the FC;", "its HEARTBEAT feeds the GCS failsafe;",
                                    "telemetry + the companion's", "NAMED_VALUE_FLOAT back"))],
        _arrow(fc.cx, fc.y + fc.h, companion.cx, companion.y,
               ("MAVLink, serial or UDP:", "telemetry, mission  ->", "<-  yaw rate + thrust (GUIDED)",
                "    or rudder (MANUAL, RC override)"), both=True, dx=10, dy=-22, anchor="start"),
        _arrow(fc.cx, fc.y, boat.cx, boat.y + boat.h, ("servos, ESC; sensors",), both=True, dx=10,
               anchor="start"),
        _text(width / 2, 652, "Layers: usvcore (shared vocabulary) <- autopilot (control math), gcs (MAVLink client), "
              "sim (plant + flight controller)", size=12, color="#44556a"),
        _text(width / 2, 668, "<- autopilot.companion (on gcs + control math), web (on gcs) <- stack, experiments, "
              "benchmarks", size=12, color="#44556a"),
        "</svg>",
    ]
    return "\n".join(parts) + "\n"


def main() -> int:
    OUT.write_text(draw(), encoding="utf-8")
    print(f"wrote {OUT}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
