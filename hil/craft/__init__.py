"""The craft as an autopilot sees it: the autopilots' frames (NED world, FRD body) against the
paper's (frames), and the PWM outputs against thrust and rudder (calibration). Shared by the
bridge, both autopilots' physics and the simulated vehicle; it imports nothing of hil."""
