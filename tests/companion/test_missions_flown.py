"""Every mission file from other ground stations is flown to its end by the companion, with each back-end, on the
3-DOF boat in a 0.2 m/s current with waves, the simulator at speed-up (real processes on 127.0.0.1)."""

from __future__ import annotations

import math
import os

import pytest

from autopilot.companion.log import read_log
from tests.companion.harness import MISSION_FILES, rig

#: simulated seconds per wall second, and the control period: the QGC SITL mission is a 3 km square (17 km, an hour
#: and a half at the boat's 3 m/s), flown at 100x with a 0.2 s control period (500 steps per wall second)
SPEEDUP = {"qgc-ardurover.plan": (100.0, 0.2)}
#: that mission takes about two minutes of wall time per back-end: run with USV_LONG_MISSIONS=1
LONG = {"qgc-ardurover.plan"}


def _missions() -> list:
    long_ok = bool(os.environ.get("USV_LONG_MISSIONS"))
    return [pytest.param(name, marks=[pytest.mark.timeout(900), pytest.mark.skipif(
        not long_ok, reason="a 17 km mission (~2 min per back-end at 100x): set USV_LONG_MISSIONS=1")])
        if name in LONG else name for name in MISSION_FILES]  # fmt: skip


@pytest.mark.parametrize("backend", ["steering", "yaw-rate"])
@pytest.mark.parametrize("mission", _missions())
def test_mission_is_flown_to_the_end(tmp_path, mission, backend, identified):
    speedup, period = SPEEDUP.get(mission, (40.0, 0.08))
    with rig(tmp_path, mission=mission, backend=backend, speedup=speedup, config=identified[backend],
             overrides=[f"controller.sample_time_s={period}"]) as r:  # fmt: skip
        r.engage()
        assert r.wait_text("engaged", 10.0)
        r.fly_to_end(timeout_s=600.0)
        texts = r.companion_texts()
        assert not any("disengaged" in t and "mission complete" not in t for t in texts), texts
        logs = sorted(r.log_dir.glob("engagement-*.csv"))
        assert len(logs) == 1
        columns, meta = read_log(logs[0])
        assert meta["backend"] == backend
        seqs = [int(s) for s in columns["target_seq"]]
        last_seq = meta["path"][-1][2][-1]
        assert seqs[-1] == last_seq, "the companion steered to the last waypoint"
        assert all(math.isfinite(float(v)) for v in columns["command"])
        # the flight controller's current item followed the companion's progress (every ground station sees it)
        assert r.vehicle.state.mission_seq == last_seq
