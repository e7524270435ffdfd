"""How the project speaks MAVLink to an autopilot: pymavlink in MAVLink 2 (dialect), the link with
its heartbeats and parameters (link), the stream rates it asks for (link_budget), message signing,
the autopilots' failsafe parameters for a silent ground station, and the traffic count of a log.
It imports nothing of hil."""
