"""The companion autopilot: the process on the boat's companion computer that follows the flight controller's mission
with the disturbance observer and MPC (``python -m autopilot run``).

Modules, pure ones first:

- ``config``: the one typed configuration (TOML + ``--set``);
- ``mission_plan``: a downloaded mission -> the path (DO_CHANGE_SPEED, DO_JUMP, skipped items);
- ``engage``: the one guard in front of every engagement, with its reasons;
- ``backends``: rudder as RC override (``steering``) or GUIDED yaw rate (``yaw-rate``): commands -> MAVLink;
- ``engagement``: the engagement state machine (typed events in, actions out: engage, re-plan, disengage, the
  timeouts, what the crew is told); ``samples``: ATTITUDE + GLOBAL_POSITION_INT -> one sample, the reboot watch;
- ``link``: the MAVLink side, on ``gcs`` (Connection, MissionClient, commands);
- ``companion``: the runtime (threads, the link, the control step on ``autopilot.follower.PathFollower``, feeding
  ``engagement``); ``receive``: its receive thread (check and file what arrives); ``station_hold``: station keeping
  at run time (``autopilot.station.StationKeeper``); ``log``: a CSV per engagement; ``plot``;
- ``identify``: ``identify-vehicle``; ``cli``: the ``run``, ``plot`` and ``identify-vehicle`` commands;
- ``metrics``: cross-track error of a flown track on straight legs and at corners; ``process``: the companion as a
  child process (tests, benchmarks).
"""
