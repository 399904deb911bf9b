"""The bundled simulator: a boat with wind, waves and current behind a simulated ArduPilot Rover (boat)
flight controller, SITL style."""
