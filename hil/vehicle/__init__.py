"""`acv vehicle`: a simulated vehicle that speaks MAVLink as ArduPilot Rover or PX4 does (flavours),
with their parameters (params) and telemetry (telemetry), on the plant FMU (sim). Imports
hil.mavlink and hil.craft."""
