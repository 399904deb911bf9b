"""Ground-control library and command line: connection, telemetry, missions, commands, emergency stop."""
