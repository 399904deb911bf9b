"""What every package of the project shares and nothing else: mission items as the MAVLink mission protocol
carries them (``usvcore.mission``) and the WGS84 <-> local North-East tangent plane (``usvcore.geo``).

It imports no other package of the project, so the controller (``autopilot``), the ground-control library
(``gcs``), the simulator (``sim``), the companion and the shore app can all build on it without an import circle.
"""
