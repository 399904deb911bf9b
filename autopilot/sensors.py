"""Temporary: the sensor presets moved to ``usvcore.sensors`` (shared with the simulator, which must not import the
controller). Only ``autopilot/closed_loop.py`` and ``sim/campaign/controllers.py`` still import them from here, until
they move into the experiments package; switch them to ``usvcore.sensors`` then and delete this module."""

from usvcore.sensors import DEFAULT_SENSORS as DEFAULT_SENSORS
from usvcore.sensors import IDEAL as IDEAL
from usvcore.sensors import SensorModel as SensorModel
from usvcore.sensors import sensor_preset as sensor_preset
