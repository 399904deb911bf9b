"""The companion's control step flown on the simulated 3-DOF boat with current and sensor noise
(experiments.path_following): the issue's lawnmower claims, against the LOS + PID baseline."""

import math

import numpy as np
import pytest

from autopilot.baseline import LosPidController
from autopilot.controller_config import LOS_PID_BASELINE, RECOMMENDED
from autopilot.follower import PathFollower
from autopilot.identification import fit_nomoto
from autopilot.path import WaypointPath
from experiments.maneuvers import turning_circle, zigzag
from experiments.path_following import fly_baseline, fly_follower, nearest_leg
from sim.config import CALM_SEA, SimConfig, with_overrides
from usvcore.sensors import sensor_preset

#: a lawnmower: four 80 m legs 25 m apart, six 90 degree corners
LAWNMOWER = WaypointPath.from_ne(
    [(0.0, 0.0), (80.0, 0.0), (80.0, 25.0), (0.0, 25.0), (0.0, 50.0), (80.0, 50.0), (80.0, 75.0), (0.0, 75.0)]
)
#: a 0.2 m/s current on top of the default light sea (3 m/s wind, 0.5 m/s gusts, 0.1 m waves)
SEA = {"current_speed_m_s": 0.2, "current_to_deg": 45.0}


@pytest.fixture(scope="module")
def identified():
    """K and T from the +/-15 deg zigzag, the turning radius from a turning circle at the planned rudder (60 % of
    the limit), both on the calm boat with perfect sensors, as a crew would identify it."""
    calm = with_overrides(SimConfig(), environment=CALM_SEA, sensors={"preset": "ideal"})
    model = fit_nomoto(zigzag(calm)).model(calm.vessel.cruise_speed_m_s)
    radius = turning_circle(calm, rudder_deg=0.6 * calm.vessel.rudder_limit_deg).diameter_m / 2.0
    return model, radius


def world(preset: str, seed: int, **sea):
    return with_overrides(SimConfig(), sensors={"preset": preset}, environment={**SEA, **sea}, seed=seed)


@pytest.mark.parametrize("seed", [1, 2])
def test_lawnmower_with_current_and_gnss_noise(identified, seed):
    model, radius = identified
    follower = PathFollower(LAWNMOWER, model, RECOMMENDED, sensor_preset("gnss"), radius, start_index=1)
    run = fly_follower(world("gnss", seed), follower)
    assert run.finished and run.reached == (1, 2, 3, 4, 5, 6, 7)
    assert run.rms_m() <= 1.8, f"RMS {run.rms_m():.2f} m"  # measured 0.8-1.2 m (the GNSS wander is 0.8 m)
    assert run.max_m() <= 5.5, f"max {run.max_m():.2f} m"  # measured 3.0-3.4 m
    assert np.max(np.abs(run.command)) <= RECOMMENDED.rudder_limit_rad + 1e-12
    assert np.max(np.abs(np.diff(run.command))) <= RECOMMENDED.rudder_rate_limit_rad_s * 0.1 + 1e-9
    assert run.max_heading_departure_rad < math.pi
    assert all(s.status.name in ("OPTIMAL", "INACCURATE") for s in run.steps[1:])


def test_corners_are_planned_the_boat_flies_the_fillet(identified):
    # with perfect sensors and no current the boat holds the planned turn within decimetres; without the wheel-over
    # point it overshoots each corner's new leg by metres
    model, radius = identified
    calm = world("ideal", 1, **CALM_SEA)
    ideal = sensor_preset("ideal")
    planned = fly_follower(calm, PathFollower(LAWNMOWER, model, RECOMMENDED, ideal, radius, start_index=1))
    unplanned = fly_follower(calm, PathFollower(LAWNMOWER, model, RECOMMENDED, ideal, 0.0, start_index=1))
    assert planned.finished and unplanned.finished
    assert np.nanmax(np.abs(planned.reference_error_m)) < 0.5  # measured 0.33 m
    # the fillet cuts the corner by R (sqrt(2) - 1) / sqrt(2) at most: it never goes outside
    assert planned.max_m() < radius * (math.sqrt(2.0) - 1.0) / math.sqrt(2.0) + 0.3
    assert unplanned.max_m() > 4.0  # measured 5.4 m


def test_baseline_completes_the_lawnmower_without_looping(identified):
    model, _ = identified
    run = fly_baseline(world("gnss", 1), LAWNMOWER, LosPidController(model, LOS_PID_BASELINE))
    assert run.finished and run.reached == (1, 2, 3, 4, 5, 6, 7)
    assert run.max_heading_departure_rad < math.pi  # no full turn anywhere
    assert np.max(np.abs(np.diff(run.command))) <= LOS_PID_BASELINE.rudder_rate_limit_rad_s * 0.1 + 1e-9


def test_nearest_leg():
    assert nearest_leg(LAWNMOWER, 40.0, -3.0) == pytest.approx((3.0, 0.0))
    assert nearest_leg(LAWNMOWER, 40.0, 24.0) == pytest.approx((1.0, math.pi))


def test_a_fix_change_mid_run_is_followed_without_a_rudder_jump(identified):
    # RTK lost at 60 s, back at 120 s (sim's sensors.schedule), the follower's noise from the receiver's report
    # (GPS_RAW_INT's fields) with the ordinary-GNSS preset as its fallback, in a 0.2 m/s current; seed 2 is the worst
    # of seeds 1-3 (its wander puts the boat 1.9 m off when the RTK fix comes back)
    model, radius = identified
    config = with_overrides(SimConfig(), sensors={"preset": "rtk", "schedule": "60:gnss, 120:rtk"}, environment=SEA,
                            seed=2)  # fmt: skip
    follower = PathFollower(WaypointPath.from_ne([(0.0, 0.0), (400.0, 0.0)]), model, RECOMMENDED,
                            sensor_preset("gnss"), radius, start_index=1)  # fmt: skip
    grades = []
    set_sensors = follower.set_sensors
    follower.set_sensors = lambda model: (grades.append(model.name), set_sensors(model))
    run = fly_follower(config, follower, max_time_s=180.0, reported_noise=True)
    assert grades == ["rtk (reported)", "gnss (reported)", "rtk (reported)"]
    t = run.time_s[1:]
    rate = np.abs(np.diff(run.command)) / np.diff(run.time_s)
    limit = RECOMMENDED.rudder_rate_limit_rad_s
    assert rate.max() <= limit * (1.0 + 1e-9)
    # taken at once, the regained fix's 1.9 m step drove the rudder at its full 40 deg/s; ramped in: 9 deg/s
    back = (t >= 118.0) & (t < 135.0)
    assert rate[back].max() <= 0.4 * limit, f"{math.degrees(rate[back].max()):.1f} deg/s after the RTK fix is back"
    steady = (t >= 135.0)
    assert np.sqrt(np.mean(run.distance_m[1:][steady] ** 2)) < 0.15  # back to RTK accuracy (measured 0.07 m max)


def test_a_planned_survey_is_flown_on_the_3dof_boat_inside_its_area(identified):
    """Issue 19's flight: a concave area with a hole, planned by gcs.survey for the identified turning radius, flown
    by the companion's control step on the 3-DOF boat in a 0.2 m/s current with GNSS noise. The true track stays in
    the water the plan was made for (the planner's clearance: 4 m of room for the boat's error) and every corner is
    reached in order."""
    from shapely.geometry import Point, Polygon

    from gcs.survey import SurveySettings, plan_survey
    from usvcore.geo import LocalFrame

    model, radius = identified
    config = with_overrides(SimConfig(), vessel={"model": "3dof"}, sensors={"preset": "gnss"},
                            environment={**SEA, "current_speed_m_s": 0.2}, seed=5)  # fmt: skip
    frame = LocalFrame(config.home_lat_deg, config.home_lon_deg)
    # an L of 160 x 120 m (north, east) with a 40 x 40 m pier-like hole, in the world's frame
    outer_ne = [(0, 0), (160, 0), (160, 60), (60, 60), (60, 120), (0, 120)]
    hole_ne = [(20, 20), (40, 20), (40, 40), (20, 40)]

    def ring(points):
        return [[frame.to_wgs84(n, e)[1], frame.to_wgs84(n, e)[0]] for n, e in [*points, points[0]]]

    area = {"type": "Polygon", "coordinates": [ring(outer_ne), ring(hole_ne)]}
    plan = plan_survey(area, SurveySettings(spacing_m=20.0, turn_radius_m=radius, clearance_m=4.0))
    assert plan.coverage >= 0.9, plan.coverage
    path = WaypointPath.from_wgs84(plan.waypoints, frame)
    follower = PathFollower(path, model, RECOMMENDED, sensor_preset("gnss"), radius, start_index=1)
    run = fly_follower(config, follower, max_time_s=3 * plan.length_m / config.vessel.cruise_speed_m_s)
    assert run.finished and run.reached == tuple(range(1, len(path))), run.reached
    water = Polygon([(e, n) for n, e in outer_ne], [[(e, n) for n, e in hole_ne]])
    outside = [(n, e) for n, e in zip(run.north_m, run.east_m, strict=True) if not water.covers(Point(e, n))]
    assert not outside, f"{len(outside)} of {len(run.north_m)} positions out of the area, e.g. {outside[:3]}"
    worst = float(np.nanmax(np.abs(run.reference_error_m)))
    assert worst <= 4.0, f"{worst:.2f} m from the planned legs and turns at worst (the clearance is 4 m)"
