"""The companion takes its measurement noise from the simulated flight controller's GPS_RAW_INT (real processes):
the receiver loses its RTK fix mid-mission and regains it (the simulator's sensors.schedule), the companion says
each change of grade and keeps steering; a GPS_RAW_INT no receiver sends is ignored with the field named."""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as M

from sim.process import wait_until
from tests.companion.harness import SEA, rig

SQUARE = "missionplanner-square.waypoints"


def _forged(msg: M.MAVLink_message) -> bytes:
    return msg.pack(M.MAVLink(None, srcSystem=1, srcComponent=1))


#: RTK lost and regained every 60 s of FC time (when the rig is ready depends on the machine's load)
SCHEDULE = ",".join(f"{60 * k}:{'gnss' if k % 2 else 'rtk'}" for k in range(1, 100))


def test_a_fix_lost_and_regained_mid_mission_changes_the_noise_and_keeps_steering(tmp_path):
    schedule = ("--set", "sensors.preset=rtk", "--set", f"sensors.schedule={SCHEDULE}")
    with rig(tmp_path, mission=SQUARE, backend="steering", speedup=10.0, sea=SEA, sim_args=schedule,
             proxy=True) as r:  # fmt: skip
        r.engage()
        assert r.wait_text("engaged (steering", 10.0), r.companion_texts()

        def noise() -> list[str]:
            return [t for t in r.companion_texts() if "measurement noise" in t]

        # the grade at engagement, then two changes (6 s of wall time apart at 10x)
        assert wait_until(lambda: len(noise()) >= 3, 60.0), r.companion_texts()
        said = noise()
        grades = ["rtk" if "rtk (reported)" in t and "fix type 6" in t else "gnss" if "gnss (reported)" in t and
                  "fix type 3" in t else t for t in said[:3]]  # fmt: skip
        assert grades in (["rtk", "gnss", "rtk"], ["gnss", "rtk", "gnss"]), said
        assert not any("disengaged" in t for t in r.companion_texts()), r.companion_texts()
        # a report no receiver sends: refused, named, the companion keeps steering
        assert r.proxy is not None
        r.proxy.inject_down(_forged(M.MAVLink_gps_raw_int_message(1, 9, 0, 0, 0, 0, 0, 0, 0, 0)))
        assert r.wait_text("ignored: GPS_RAW_INT.fix_type 9 is out of range", 10.0), r.companion_texts()
        steps = len(r.positions)
        assert wait_until(lambda: len(r.positions) > steps + 10, 10.0)
        assert not any("disengaged" in t for t in r.companion_texts())
