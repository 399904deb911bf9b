"""What every package of the project shares and nothing else: mission items as the MAVLink mission protocol
carries them (``usvcore.mission``), the WGS84 <-> local North-East tangent plane (``usvcore.geo``), the typed
TOML configuration with ``--set section.key=value`` overrides that the simulator, the companion and the stack
declare their settings with (``usvcore.typed_config``), and a child process with its output read and a bounded
stop (``usvcore.child_process``, for the simulator, the companion, the stack launcher and the tests' helpers).

It imports no other package of the project, so the controller (``autopilot``), the ground-control library
(``gcs``), the simulator (``sim``), the companion and the shore app can all build on it without an import circle.
"""
