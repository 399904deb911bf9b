"""What every package of the project shares and nothing else: mission items as the MAVLink mission protocol
carries them (``usvcore.mission``), the WGS84 <-> local North-East tangent plane (``usvcore.geo``), the typed
TOML configuration with ``--set section.key=value`` overrides that the simulator, the companion and the stack
declare their settings with (``usvcore.typed_config``), and a child process with its output read and a bounded
stop (``usvcore.child_process``, for the simulator, the companion, the stack launcher and the tests' helpers).

The vocabulary the controller, the ground station and the simulated boat and flight controller share, one module
each, so the simulator never imports the controller it tests nor the client that drives it: angle wrapping
(``usvcore.angles``), the Serret-Frenet errors to one path segment (``usvcore.segment``), the HEU-3 boat's data
(``usvcore.boats``), sensor-noise presets (``usvcore.sensors``) and GNSS fix grades as a receiver reports them
(``usvcore.gnss_grades``), ArduPilot Rover's mode table (``usvcore.rover_modes``) and MAVLink 2 signing keys with the
signature-checking codec (``usvcore.signing``).

It imports no other package of the project, so the controller (``autopilot``), the ground-control library
(``gcs``), the simulator (``sim``), the companion and the shore app can all build on it without an import circle.
"""
