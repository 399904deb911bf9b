"""The companion's ``plot`` over a whole trip, on logs from a real flight (the simulator and the companion as real
processes): engaged, taken over by the operator (mode change), engaged again and stopped on request gives two
engagement logs; the trip's figure draws both, each as its own line, in time order on one clock, with the time
between them shaded; the command line takes the directory or the files, and says what is wrong with a bad one."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

from autopilot.__main__ import main
from autopilot.companion.log import read_log
from autopilot.companion.plot import draw_trip, load_trip
from sim.process import wait_until
from tests.companion.harness import mission_home, rig
from tests.harness import REPO_ROOT

SQUARE = "missionplanner-square.waypoints"
PNG = b"\x89PNG\r\n\x1a\n"
SCREENSHOTS = REPO_ROOT / "out" / "screenshots"


def _steps(r) -> int:
    """Rows written so far (a log being written may not have its header yet)."""
    return sum(max(0, len(p.read_text().splitlines()) - 1) for p in r.log_dir.glob("engagement-*.csv"))


def test_a_trip_of_two_engagements_in_one_figure(tmp_path, capsys):
    with rig(tmp_path, mission=SQUARE, backend="steering", home=mission_home(SQUARE)) as r:
        r.engage()
        assert wait_until(lambda: _steps(r) >= 25, 30.0), "25 steps of the first engagement"
        r.vehicle.set_mode("HOLD")  # the operator takes over
        assert r.wait_text("disengaged: mode changed to HOLD", 10.0), r.companion_texts()
        first = _steps(r)
        r.vehicle.set_mode("MANUAL")
        r.engage()
        assert wait_until(lambda: _steps(r) >= first + 25, 30.0), "25 steps of the second engagement"
        r.command(M.MAV_CMD_DO_PAUSE_CONTINUE, 0)
        assert r.wait_text("disengaged: stopped by request", 10.0), r.companion_texts()
        logs = sorted(r.log_dir.glob("engagement-*.csv"))
    assert len(logs) == 2

    trip = load_trip([r.log_dir])
    walls = [read_log(p)[0]["wall_time_s"] for p in logs]
    order = sorted(range(2), key=lambda k: walls[k][0])
    assert [e.name for e in trip.engagements] == [logs[k].name for k in order]
    fcs = [read_log(logs[k])[0]["fc_time_s"] for k in order]
    assert trip.clock == "fc_time_s" and trip.start_s == fcs[0][0]  # one boot: the simulator's (sped-up) time
    (gap,) = trip.gaps
    assert gap == (fcs[0][-1] - trip.start_s, fcs[1][0] - trip.start_s)
    assert 0.0 < gap[0] < gap[1]  # the operator's take-over and the second engagement's start between them
    assert [e.name for e in load_trip(reversed(logs)).engagements] == [e.name for e in trip.engagements]

    fig = draw_trip(trip)
    _track, xte, command, estimates = fig.axes
    lines = [line for line in xte.get_lines() if len(line.get_xdata()) > 2]
    assert len(lines) == 2  # one per engagement, not joined across the gap
    for line, e in zip(lines, trip.engagements, strict=True):
        assert list(line.get_xdata()) == e.t and list(line.get_ydata()) == e.columns["cross_track_m"]
    for ax in (xte, command, estimates):
        (shade,) = ax.patches
        x0, x1 = shade.get_x(), shade.get_x() + shade.get_width()
        assert (x0, x1) == pytest.approx(gap)
    assert "2 engagements" in fig.axes[0].get_title()

    kept = SCREENSHOTS / "companion-trip.png"  # kept to look at, as the browser tests keep theirs
    assert main(["plot", str(r.log_dir), "--out", str(kept)]) == 0
    assert kept.read_bytes()[:8] == PNG
    assert main(["plot", *map(str, logs), "--out", str(tmp_path / "files.png")]) == 0
    assert (tmp_path / "files.png").read_bytes()[:8] == PNG
    capsys.readouterr()
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["plot", str(empty), "--out", str(tmp_path / "x.png")]) == 2
    assert f"{empty}: no engagement-*.csv in this directory" in capsys.readouterr().err
    assert main(["plot", str(logs[0]), str(tmp_path / "gone.csv"), "--out", str(tmp_path / "x.png")]) == 2
    assert "gone.csv" in capsys.readouterr().err and not (tmp_path / "x.png").exists()
