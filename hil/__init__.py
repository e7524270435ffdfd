"""Hardware-in-the-loop: MAVLink and ArduPilot SITL links for the hovercraft controller."""
