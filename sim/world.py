"""The simulated world: one boat (``sim.vessel``) in one sea (``sim.environment``) seen by its sensors.

``World.step(command, dt)`` advances simulated time by ``dt``, sub-stepping the physics at ``physics_dt_s`` (the
environment's loads are refreshed every ``ENV_LOADS_DT_S``);
``measure()`` gives the (noisy) sensor reading; ``disturbance()`` the true loads, for plots and for comparing with
the companion's disturbance estimate. Pure: no I/O, no wall clock. The environment and the sensors draw from
independent streams spawned from ``config.seed``, so the same seed gives an identical run and sensor noise
settings do not change the sea.
"""

from __future__ import annotations

import math

import numpy as np

from sim.config import SimConfig
from sim.environment import SAMPLE_DT_S, Environment
from sim.sensors import Measurement, Sensors
from sim.vessel import ActuatorCommand, Disturbance, VesselState, make_model
from usvcore.geo import LocalFrame

#: the environment's loads (current, wind, wave drift) are re-evaluated at this period and held in between: gusts
#: and drift forces have correlation times of seconds (and are sampled at this period, ``SAMPLE_DT_S``), the boat
#: turns at most a few degrees in 0.1 s, and it makes the physics about a third faster in a rough sea
ENV_LOADS_DT_S = SAMPLE_DT_S


class World:
    """Boat + sea + sensors on the simulated clock ``time_s`` (seconds since start)."""

    def __init__(self, config: SimConfig, state: VesselState | None = None):
        self.config = config
        self.frame = LocalFrame(config.home_lat_deg, config.home_lon_deg)
        env_rng, sensor_rng = np.random.default_rng(config.seed).spawn(2)
        self.model = make_model(config.vessel, config.environment.water_density_kg_m3)
        self.environment = Environment(config.environment, config.vessel, env_rng)
        self.sensors = Sensors(config.sensors, self.frame, sensor_rng)
        self.state = state if state is not None else VesselState()
        self.command = ActuatorCommand()
        self.time_s = 0.0
        self._m33 = config.vessel.inertia_kg_m2 + config.vessel.added_inertia_yaw_kg_m2
        self._since_loads_s = math.inf  # simulated time since the loads were last evaluated: due at the first step
        self._loads = (0.0, 0.0, 0.0, 0.0, 0.0)
        self._split: tuple[float, int, float] = (-1.0, 0, 0.0)  # (dt, sub-steps, their length) of the last step

    def step(self, command: ActuatorCommand, dt: float) -> None:
        """Hold ``command`` for ``dt`` seconds of simulated time (sub-stepped at ``physics_dt_s``)."""
        if not (math.isfinite(dt) and dt >= 0.0):
            raise ValueError(f"dt must be a non-negative number of seconds, got {dt!r}")
        if not (math.isfinite(command.rudder_rad) and math.isfinite(command.throttle)):
            raise ValueError(f"actuator command must be finite, got {command!r}")
        self.command = command
        if dt != self._split[0]:  # callers step at one period: the sub-steps worked out once
            n = max(1, math.ceil(dt / self.config.physics_dt_s - 1e-9)) if dt > 0.0 else 0
            self._split = (dt, n, dt / n if n else 0.0)
        _, n, h = self._split
        # the hot loop runs on plain float tuples; VesselState is built once per call. The environment only matters
        # when loads are evaluated, so it is advanced in one go just before that, and at the end so that its clock
        # equals ``time_s`` between calls (its random processes are sampled on their own fixed time grid).
        integrate, env = self.model.integrate, self.environment
        loads, advance = env.loads_floats, env.advance
        rudder, throttle = command.rudder_rad, command.throttle
        s = self.state
        x = (s.north_m, s.east_m, s.heading_rad, s.u_m_s, s.v_m_s, s.r_rad_s, s.rudder_rad, s.prop)
        since, dist, refresh = self._since_loads_s, self._loads, ENV_LOADS_DT_S - 1e-9
        pending = 0.0  # simulated time the environment has not been advanced over yet
        for _ in range(n):
            if since >= refresh:  # refresh the environment's loads every ENV_LOADS_DT_S (they vary slowly)
                if pending:
                    advance(pending)
                    pending = 0.0
                dist = loads(x[2], x[3], x[4])
                since = 0.0
            x = integrate(x, rudder, throttle, dist, h)
            pending += h
            since += h
        if pending:
            advance(pending)
        self._since_loads_s, self._loads = since, dist
        self.state = VesselState(*x)
        self.time_s += dt

    def measure(self) -> Measurement:
        return self.sensors.measure(self.time_s, self.state, self.command, self.environment.current_ne())

    def disturbance(self) -> Disturbance:
        """The true environmental loads on the boat now."""
        return self.environment.loads(self.state)

    def yaw_disturbance_rad_s2(self) -> float:
        """The paper's d(t) (eq. 6): the yaw acceleration the environment's moment gives, rad/s^2."""
        return self.disturbance().moment_yaw_n_m / self._m33

    def set_state(self, state: VesselState) -> None:
        """Put the boat somewhere (tests, resets); the sea and the clock go on."""
        self.state = state
