"""A fence breach stops the companion like any mode change (real processes: simulator, companion, shore): the boat
flies its mission under the companion's steering out of an inclusion circle, the simulator's FENCE_ACTION switches
it to HOLD, and the companion disengages at once and sends nothing more."""

from __future__ import annotations

import time

from pymavlink.dialects.v20 import ardupilotmega as M

from gcs import load_mission
from gcs.mission_protocol import FENCE
from sim.process import wait_until
from tests.companion.harness import MISSIONS, mission_home, rig
from usvcore.fence import Fence, FenceCircle
from usvcore.fence_items import fence_to_items

SQUARE = "missionplanner-square.waypoints"  # legs of 100-200 m round home
COMMANDS = ("RC_CHANNELS_OVERRIDE", "SET_ATTITUDE_TARGET")


def _is_release(msg) -> bool:
    return msg.get_type() == "RC_CHANNELS_OVERRIDE" and msg.chan1_raw == 0 and msg.chan3_raw == 0


def test_a_fence_breach_disengages_the_companion_and_nothing_more_is_sent(tmp_path):
    home = mission_home(SQUARE)
    calm = ('vessel.model="3dof"', "environment.current_speed_m_s=0", "environment.wave_height_m=0",
            "environment.wind_speed_m_s=0")  # no drift out of the fence before the companion engages
    # 5x, not 20x: the companion's telemetry must stay fresh on a loaded machine until the breach
    with rig(tmp_path, mission=None, backend="steering", home=home, proxy=True, sea=calm, arm=False,
             speedup=5.0) as r:  # fmt: skip
        r.vehicle.missions.upload(load_mission(MISSIONS / SQUARE).items)
        r.vehicle.missions.upload(fence_to_items(Fence(circles=(FenceCircle(*home, 50.0),))), FENCE)
        for name, value in (("FENCE_ENABLE", 1), ("FENCE_ACTION", 2), ("FENCE_MARGIN", 2.0)):  # 2: HOLD
            r.vehicle.params.set(name, value)
        r.vehicle.set_mode("MANUAL")
        r.vehicle.arm()
        fc_texts = lambda: [t for _, c, t in list(r.texts) if c == M.MAV_COMP_ID_AUTOPILOT1]  # noqa: E731
        assert not any(t.startswith("Fence") for t in fc_texts()), fc_texts()  # inside the fence at home
        r.engage()
        assert r.wait_text("engaged (steering", 5.0), r.companion_texts()
        assert wait_until(lambda: any(t.startswith("Fence breached: inclusion circle 1") for t in fc_texts()), 120.0), \
            fc_texts()  # fmt: skip
        assert r.wait_text("disengaged: mode changed to HOLD", 5.0), r.companion_texts()
        assert r.proxy is not None
        breach_s = next(at for at, c, t in list(r.texts) if c == M.MAV_COMP_ID_AUTOPILOT1 and t.startswith("Fence"))
        steered = [x for x in r.proxy.sent(COMMANDS) if not _is_release(x.msg) and x.at_s < breach_s]
        assert len(steered) > 20, "the companion was steering when the boat breached"
        hold_seen = [x.at_s for x in r.proxy.records if x.direction == "down" and x.msg.get_type() == "HEARTBEAT"
                     and x.msg.get_srcComponent() == 1 and x.msg.custom_mode == 4
                     and x.at_s >= breach_s - 1.0]  # fmt: skip
        assert hold_seen
        time.sleep(2.0)  # would an in-flight loop still send?
        late = [x for x in r.proxy.sent(COMMANDS, since_s=hold_seen[0] + 0.05) if not _is_release(x.msg)]
        assert late == [], f"{len(late)} commands after the fence's mode change"
        assert r.vehicle.state.mode == "HOLD" and r.vehicle.state.armed
