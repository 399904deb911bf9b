"""The companion takes its measurement noise from the simulated flight controller's GPS_RAW_INT (real processes):
the receiver loses its RTK fix mid-mission and regains it (the simulator's sensors.schedule), the companion says
each change of grade and keeps steering; a GPS_RAW_INT no receiver sends is ignored with the field named. The
cross-track error it sends the crew (its estimate's, with the estimate's 1-sigma ``xte_sd_m``) holds the true one
(the simulator's truth stream) within its band, a band that narrows with RTK and widens without it."""

from __future__ import annotations

import statistics

from pymavlink.dialects.v20 import ardupilotmega as M

from sim.process import wait_until
from tests.companion.harness import SEA, BandSample, CrossTrackBand, rig

SQUARE = "missionplanner-square.waypoints"


def _forged(msg: M.MAVLink_message) -> bytes:
    return msg.pack(M.MAVLink(None, srcSystem=1, srcComponent=1))


#: RTK lost and regained every 60 s of FC time (when the rig is ready depends on the machine's load)
GRADE_S = 60
SCHEDULE = ",".join(f"{GRADE_S * k}:{'gnss' if k % 2 else 'rtk'}" for k in range(1, 100))
#: the values on straight legs the band is judged on (about 2.5 s of FC time apart at 10x: 4 Hz of wall time)
BAND_SAMPLES = 20
#: after a change of grade the band is judged again this long after it (FC s; a regained fix is taken in over 10 s)
SETTLE_S = 15.0


def _grade(sample: BandSample) -> str | None:
    """The simulated receiver's grade at the sample's time, None just after a change."""
    if sample.time_s % GRADE_S < SETTLE_S:
        return None
    return "gnss" if int(sample.time_s // GRADE_S) % 2 else "rtk"


def check_the_band(samples: list[BandSample]) -> None:
    """The true cross-track error within 4 sigma of the estimate most of the time (loose: a loaded machine delays
    the shore's copy), and the band as wide as the receiver is good: centimetres with RTK, most of a metre with an
    ordinary GNSS (its 0.8 m wander, which no averaging removes)."""
    within = [s.sigmas <= 4.0 for s in samples]
    assert sum(within) >= 0.8 * len(samples), [(round(s.true_m, 2), round(s.estimate_m, 2), round(s.sd_m, 3))
                                                for s in samples]  # fmt: skip
    sds = {grade: [s.sd_m for s in samples if _grade(s) == grade] for grade in ("rtk", "gnss")}
    if sds["rtk"]:
        assert statistics.median(sds["rtk"]) < 0.1, sds
    if sds["gnss"]:
        assert 0.5 < statistics.median(sds["gnss"]) < 1.5, sds
    assert sds["rtk"] or sds["gnss"], sds


def test_a_fix_lost_and_regained_mid_mission_changes_the_noise_and_keeps_steering(tmp_path):
    schedule = ("--set", "sensors.preset=rtk", "--set", f"sensors.schedule={SCHEDULE}", "--truth-hz", "5")
    with rig(tmp_path, mission=SQUARE, backend="steering", speedup=10.0, sea=SEA, sim_args=schedule,
             proxy=True) as r:  # fmt: skip
        band = CrossTrackBand(r.conn)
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
        assert wait_until(lambda: len(band.straight_leg_samples(SQUARE)) >= BAND_SAMPLES, 60.0), \
            f"{len(band.straight_leg_samples(SQUARE))} values on straight legs; {r.companion_texts()[-4:]}"
        check_the_band(band.straight_leg_samples(SQUARE))
