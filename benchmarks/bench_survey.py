"""Survey planning time (gcs.survey.plan_survey): a 1 km x 1 km area with two moored-buoy exclusions and a
concave notch, at 10 m and 25 m spacing, turning radius 0 and 8 m, and crosshatched. Median of 3 runs on this
machine (wall clock, single thread)."""

from __future__ import annotations

import statistics
import time

from gcs.survey import SurveySettings, plan_survey
from usvcore.geo import LocalFrame

FRAME = LocalFrame(47.66, -122.10)
REPEATS = 3


def ring(points: list[tuple[float, float]]) -> list[list[float]]:
    out = [[lon, lat] for lat, lon in (FRAME.to_wgs84(n, e) for e, n in points)]
    return out + [out[0]]


def square(x: float, y: float, size: float) -> list[tuple[float, float]]:
    return [(x, y), (x + size, y), (x + size, y + size), (x, y + size)]


AREA = {"type": "Polygon", "coordinates": [ring([(0, 0), (1000, 0), (1000, 1000), (600, 1000), (600, 700),
                                                 (400, 700), (400, 1000), (0, 1000)])]}  # fmt: skip
EXCLUSIONS = [{"type": "Polygon", "coordinates": [ring(square(200, 300, 30))]},
              {"type": "Polygon", "coordinates": [ring(square(750, 450, 20))]}]  # fmt: skip


def main() -> None:
    print("| spacing | turn radius | crosshatch | lines | length | coverage | plan ms |")
    print("| ---: | ---: | --- | ---: | ---: | ---: | ---: |")
    for spacing, radius, crosshatch in ((25.0, 0.0, False), (25.0, 8.0, False), (10.0, 0.0, False),
                                        (10.0, 8.0, False), (25.0, 8.0, True)):  # fmt: skip
        settings = SurveySettings(spacing, turn_radius_m=radius, crosshatch=crosshatch)
        times = []
        for _ in range(REPEATS):
            start = time.perf_counter()
            plan = plan_survey(AREA, settings, EXCLUSIONS)
            times.append(time.perf_counter() - start)
        print(f"| {spacing:g} m | {radius:g} m | {'yes' if crosshatch else 'no'} | {plan.line_count} | "
              f"{plan.length_m / 1000:.1f} km | {plan.coverage * 100:.1f} % | {statistics.median(times) * 1e3:.0f} |")


if __name__ == "__main__":
    main()
