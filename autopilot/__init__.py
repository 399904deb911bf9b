"""Companion-computer autopilot: the paper's Nomoto error model, nonlinear disturbance observer and MPC,
path geometry and K/T identification (pure math), and the MAVLink link to the flight controller."""
