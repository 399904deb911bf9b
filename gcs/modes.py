"""Temporary: the Rover mode table moved to ``usvcore.rover_modes`` (shared with the simulator, which must not import
the ground-control library; ``gcs.RoverMode`` stays the public name). Only ``web/api/vehicles.py`` still imports it
from here, until its split into one router per resource lands; switch it to ``usvcore.rover_modes`` then and delete
this module."""

from usvcore.rover_modes import RoverMode as RoverMode
from usvcore.rover_modes import mode_from_name as mode_from_name
